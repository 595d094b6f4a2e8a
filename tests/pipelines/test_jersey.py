"""The jersey reader on drawn images: a coloured torso over a grey deck, under white and warm light."""

from __future__ import annotations

import numpy as np
import pytest

from patriot.pipelines.jersey import ROLES, classify_jersey, torso_region

# sRGB jersey colours as a colour chart names them (not the renderer's paints)
CHART = {
    "yellow": (250, 215, 20),
    "blue": (20, 60, 200),
    "green": (30, 150, 50),
    "red": (210, 25, 20),
    "purple": (120, 40, 160),
    "brown": (120, 70, 30),
    "white": (245, 245, 245),
}
DECK = (60, 61, 63)  # a dark grey non-skid
BOX = np.array([40.0, 20.0, 60.0, 80.0])  # a 60 px tall person


def scene(jersey: tuple[int, int, int], light: tuple[float, float, float]) -> np.ndarray:
    """(120, 100, 3) BGR: the deck, a person's box of trousers with the jersey on its torso, all
    under ``light`` (per-channel RGB gains applied in linear light)."""
    rgb = np.empty((120, 100, 3))
    rgb[:] = DECK
    rgb[20:80, 40:60] = (50, 52, 60)  # trousers, boots, skin: none of the jersey
    rows, _ = torso_region(BOX)
    rgb[rows.start - 2 : rows.stop + 2, 38:62] = jersey
    linear = (rgb / 255.0) ** 2.2 * np.asarray(light)
    return (np.clip(linear, 0, 1) ** (1 / 2.2) * 255).round().astype(np.uint8)[..., ::-1]


@pytest.mark.parametrize(
    "light", [(1.0, 1.0, 1.0), (1.0, 0.72, 0.45), (0.35, 0.35, 0.4)], ids=["noon", "warm", "dim"]
)
@pytest.mark.parametrize("role", ROLES)
def test_each_jersey_reads_as_its_colour_in_any_light(role, light):
    assert classify_jersey(scene(CHART[role], light), BOX).role == role


def test_a_grey_torso_or_a_tiny_box_is_unknown():
    assert classify_jersey(scene((90, 92, 95), (1.0, 1.0, 1.0)), BOX).role == "unknown"
    image = scene(CHART["red"], (1.0, 1.0, 1.0))
    assert classify_jersey(image, np.array([48.0, 30.0, 50.0, 33.0])).role == "unknown"
