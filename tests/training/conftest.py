"""One torch thread: on a shared 2-core machine, torch's default of one thread per core runs
these tiny networks 10-100× slower (the threads spin against each other)."""

import pytest
import torch

from patriot.data.coco_dataset import load_coco
from tests.models.tiny import toy_dataset

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    """The toy dataset (tests.models.tiny.toy_dataset), loaded once a test module."""
    return load_coco(toy_dataset(tmp_path_factory.mktemp("toy") / "ds"))
