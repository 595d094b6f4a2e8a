"""Where the network pipelines find their weights: ``$PATRIOT_WEIGHTS`` when set (e.g. a new
training run's exports, or a GPU run's), else the weights shipped in the package
(``patriot/weights/``, with their records in :mod:`patriot.weights.records`). Kept free of torch
so the registry stays light."""

from __future__ import annotations

import os
from pathlib import Path

from patriot.weights.records import SHIPPED_DIR

ENVIRONMENT = "PATRIOT_WEIGHTS"


def weights_dir() -> Path:
    """The directory of ``<model>.pt`` files the pipelines load by default."""
    chosen = os.environ.get(ENVIRONMENT)
    return Path(chosen) if chosen else SHIPPED_DIR
