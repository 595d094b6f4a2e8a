"""Shared fixtures: the default rig, the F/A-18 model, random poses on the deck."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import torchvision  # noqa: F401  (before any EGL context: loading it after one segfaults here)

from patriot.assets import load_aircraft, load_deck, load_rig

torch.set_num_threads(1)  # tiny test networks run 10-100x slower with 2 threads on a shared machine


@pytest.fixture(scope="session", autouse=True)
def onnx_cache(tmp_path_factory):
    """ONNX exports of the tests' checkpoints go to a fresh directory, not the user's cache."""
    path = tmp_path_factory.mktemp("onnx-cache")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("PATRIOT_ONNX_CACHE", str(path))
        yield path


@pytest.fixture(scope="session")
def rig():
    return load_rig("island")


@pytest.fixture(scope="session")
def deck():
    return load_deck()


@pytest.fixture(scope="session")
def fa18():
    return load_aircraft("fa18")


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
