"""Shared fixtures: the default rig, the F/A-18 model, random poses on the deck."""

from __future__ import annotations

import numpy as np
import pytest

from patriot.assets import load_aircraft, load_deck, load_rig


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
