"""How much a render will write, checked before anything is rendered or allocated.

The estimate is per image from its resolution: the PNGs this renderer writes take about 0.5–0.9
bytes per pixel for a clean deck and up to about 1.5 with sensor noise (measured at 960×540 and
1920×1080). A plan the free disk cannot hold is refused; a large one needs ``--yes``.
"""

from __future__ import annotations

import shutil
import sys
from dataclasses import dataclass
from pathlib import Path

from patriot.errors import PatriotError

CLEAN_BYTES_PER_PIXEL = 1.0  # PNG of a noise-free render, rounded up
NOISY_BYTES_PER_PIXEL = 1.5  # PNG with sensor noise, rounded up
MAX_IMAGES_WITHOUT_YES = 20_000
MAX_BYTES_WITHOUT_YES = 10e9
LABEL_BYTES_PER_IMAGE = 2_000  # annotations.json and truth.jsonl, per image, generously


@dataclass(frozen=True)
class RenderPlan:
    """What a render will write: ``images`` PNGs of about ``pixels_per_image`` pixels each."""

    images: int
    pixels_per_image: float  # mean over the cameras
    bytes_per_pixel: float
    detail: str  # e.g. "100 frames × 7 cameras at 960×540"
    at_most: bool = False  # an upper bound (synth: bursts and camera subsets are drawn at random)

    @property
    def bytes(self) -> float:
        """Estimated disk use in bytes."""
        return self.images * (self.pixels_per_image * self.bytes_per_pixel + LABEL_BYTES_PER_IMAGE)

    def describe(self) -> str:
        bound = "at most " if self.at_most else ""
        return f"{bound}{self.images:,} images ({self.detail}), about {format_bytes(self.bytes)}"


def format_bytes(count: float) -> str:
    """``count`` bytes in the largest unit that keeps it at 1 or more (decimal units: 1 GB = 1e9 B)."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if count >= size:
            return f"{count / size:.1f} {unit}"
    return f"{count:.0f} B"


def _free_bytes(out_dir: Path) -> int:
    """Free bytes on the file system that will hold ``out_dir`` (its nearest existing ancestor)."""
    place = Path(out_dir).absolute()
    while not place.exists():
        place = place.parent
    return shutil.disk_usage(place).free


def check_plan(plan: RenderPlan, out_dir: Path, *, yes: bool = False, verb: str = "render") -> None:
    """Print the plan (one line on stderr); refuse it when the disk is too small, or when it is
    large and not confirmed with ``yes``."""
    free = _free_bytes(out_dir)
    if plan.bytes > free:
        raise PatriotError(
            f"plan: {plan.describe()}, more than the {format_bytes(free)} free for {out_dir}; "
            "render fewer frames, cameras or a smaller --scale"
        )
    if not yes and (plan.images > MAX_IMAGES_WITHOUT_YES or plan.bytes > MAX_BYTES_WITHOUT_YES):
        raise PatriotError(
            f"plan: {plan.describe()}: over {MAX_IMAGES_WITHOUT_YES:,} images or "
            f"{format_bytes(MAX_BYTES_WITHOUT_YES)}; pass --yes to go ahead"
        )
    print(f"patriot {verb}: {plan.describe()}", file=sys.stderr)
