"""The torch device a network runs on, from the ``--device`` option (training and pipelines alike)."""

from __future__ import annotations

import torch

from patriot.errors import PatriotError


def pick_device(name: str) -> torch.device:
    """``auto`` → cuda when available, else cpu; otherwise the named device (``cuda`` where CUDA
    is not available is a one-line error)."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise PatriotError(f"--device {name}: CUDA is not available here")
    return torch.device(name)
