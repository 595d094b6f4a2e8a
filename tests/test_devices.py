"""pick_device: the --device option as a torch device."""

from __future__ import annotations

import pytest
import torch

from patriot.devices import pick_device
from patriot.errors import PatriotError


def test_auto_picks_cuda_only_where_it_is_available():
    assert pick_device("auto").type == ("cuda" if torch.cuda.is_available() else "cpu")
    assert pick_device("cpu") == torch.device("cpu")


@pytest.mark.skipif(torch.cuda.is_available(), reason="needs a machine without CUDA")
def test_cuda_without_cuda_is_a_one_line_error():
    with pytest.raises(PatriotError, match="--device cuda:1: CUDA is not available"):
        pick_device("cuda:1")
