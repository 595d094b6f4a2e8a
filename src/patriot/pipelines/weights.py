"""Where the network pipelines find their weights: ``$PATRIOT_WEIGHTS`` when set (e.g. the
work-in-progress checkpoints under ``references/checkpoints/``, or a GPU run's), else the weights
shipped in the package (``patriot/weights/``). Kept free of torch so the registry stays light."""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

SHIPPED_DIR = Path(str(resources.files("patriot"))) / "weights"
ENVIRONMENT = "PATRIOT_WEIGHTS"


def weights_dir() -> Path:
    """The directory of ``<model>.pt`` files the pipelines load by default."""
    chosen = os.environ.get(ENVIRONMENT)
    return Path(chosen) if chosen else SHIPPED_DIR
