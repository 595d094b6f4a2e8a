"""One torch thread: on a shared 2-core machine, torch's default of one thread per core runs
these tiny networks 10-100× slower (the threads spin against each other)."""

import torch

torch.set_num_threads(1)
