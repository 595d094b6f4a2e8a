"""Shared fixtures of the pipeline tests."""

from __future__ import annotations

import cv2
import pytest

from patriot.cli import main
from patriot.data.rendered import RenderedDataset
from tests.egl import skip_without_egl

OUTLINE_CAMERAS = ["pano_1", "pano_2", "fixed_fwd"]


@pytest.fixture(scope="session")
def outline_clip(tmp_path_factory) -> RenderedDataset:
    """Frame 0 of the built-in scenario (nominal airframes) at half size (480×270) in three cameras."""
    out = tmp_path_factory.mktemp("render") / "clip"
    argv = ["render", "two-aircraft-occlusion", "--out", str(out), "--scale", "0.5", "--max-frames", "1"]
    skip_without_egl()
    assert main([*argv, "--cameras", *OUTLINE_CAMERAS, "--quiet"]) == 0
    return RenderedDataset(out)


@pytest.fixture(scope="session")
def outline_scene(outline_clip):
    """:func:`outline_clip`'s frame: (cameras by name, BGR images by camera, the true F/A-18 poses)."""
    dataset = outline_clip
    frame = dataset.frames()[0]
    images = {name: cv2.imread(str(path)) for name, path in frame.image_paths.items()}
    aircraft = [a for a in frame.truth.assets if a.class_name == "fa18"]
    return dataset.camera_by_name, images, aircraft
