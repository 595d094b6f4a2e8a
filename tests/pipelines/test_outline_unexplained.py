"""A box that holds no aircraft costs the outline refinement nothing: a pose whose keypoints no
aircraft type explains, with no track near, is left as given, while the time step's aircraft are
refined as without it (pipelines/outline.py, ``OutlineRefiner.answers_to_nothing``).

The box is one a detector finds on the built-in scenario every frame: deck markings at the right
edge of pano_4, solved as an MH-60 at (161.1, 39.7) with keypoints no type fits. The scene is the
built-in scenario's frame 0 at half size (480×270) in the cameras that see the two F/A-18s
(pano_1, pano_2, fixed_fwd) and the box (pano_4, fixed_aft); the counts asserted are fits, never
seconds."""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np
import pytest

from patriot.cli import main
from patriot.data.rendered import RenderedDataset
from patriot.pipelines.outline import OutlineRefiner
from patriot.records import DeckPose, TypeEvidence
from tests.egl import skip_without_egl

CAMERAS = ["pano_1", "pano_2", "fixed_fwd", "pano_4", "fixed_aft"]
# The solver's pose of the box on the deck markings, as the hrnet pipeline gave it.
MARKINGS = DeckPose(
    "D2",
    "mh60",
    161.146,
    39.691,
    6.455,
    0.365,
    np.diag([1.2, 3.6, 0.04]),
    type_evidence=TypeEvidence(votes=(("fa18", 0.365),), unexplained=True),
    wings="spread",
    cameras=("pano_4",),
)


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    """(cameras by name, BGR images by camera, the true F/A-18 poses, the solver's stand-in for them:
    each true pose 0.2 m and 0.8° off)."""
    out = tmp_path_factory.mktemp("render") / "clip"
    skip_without_egl()
    argv = ["render", "two-aircraft-occlusion", "--out", str(out), "--scale", "0.5", "--max-frames", "1"]
    assert main([*argv, "--cameras", *CAMERAS, "--quiet"]) == 0
    dataset = RenderedDataset(out)
    frame = dataset.frames()[0]
    images = {name: cv2.imread(str(path)) for name, path in frame.image_paths.items()}
    truth = [a for a in frame.truth.assets if a.class_name == "fa18"]
    solved = [
        replace(a, id=f"D{i}", x=a.x + 0.2, yaw_deg=a.yaw_deg - 0.8, covariance=np.eye(3) * 0.01)
        for i, a in enumerate(truth)
    ]
    return dataset.camera_by_name, images, truth, solved


def test_the_box_holds_no_aircraft_and_no_start_fits_it(scene):
    """Why every fit of its search fails: nothing is there. The renderer's truth has no aircraft
    within 100 m of the box, the views are the cameras that see its deck point, and with its
    keypoints taken as explained the full new-aircraft search runs (own fit, other wings, four
    turns, twenty slid starts, fourteen swept) and trusts none: the pose stands unrefined."""
    cameras, images, truth, _ = scene
    assert min(math.hypot(a.x - MARKINGS.x, a.y - MARKINGS.y) for a in truth) > 100.0
    assert OutlineRefiner.views_of(MARKINGS, images, cameras) == ["pano_4", "fixed_aft"]
    explained = replace(MARKINGS, type_evidence=TypeEvidence(votes=MARKINGS.type_evidence.votes))
    result = OutlineRefiner().refine([explained], images, cameras)
    assert result.work.fits == 40
    (settled,) = result.poses
    assert settled.outline_px is None and (settled.x, settled.y) == (MARKINGS.x, MARKINGS.y)


def test_the_box_costs_no_fit_and_the_aircraft_are_refined_as_without_it(scene):
    """With the box among the step's poses and no track near it: no fit is spent on it (it was 40
    a step), it comes back as given, and the aircraft take the fits and poses they take alone."""
    cameras, images, truth, solved = scene
    alone = OutlineRefiner().refine(solved, images, cameras)
    with_box = OutlineRefiner().refine([*solved, MARKINGS], images, cameras)
    assert with_box.work.fits == alone.work.fits == len(solved)
    assert with_box.work.unexplained == 1 and with_box.work.aircraft == len(solved)
    assert with_box.poses[-1] is MARKINGS
    for pose, lone, true in zip(with_box.poses[:-1], alone.poses, truth, strict=True):
        assert (pose.x, pose.y, pose.yaw_deg) == (lone.x, lone.y, lone.yaw_deg)
        assert math.hypot(pose.x - true.x, pose.y - true.y) < 0.15  # the refinement's own accuracy
        assert abs(pose.yaw_deg - true.yaw_deg) < 0.6


def test_an_unexplained_pose_beside_a_track_is_still_searched(scene):
    """Keypoints no type explains, but a track's prediction within ``duplicate_prior_m``: the pose
    may keep that track (the tracker's second pass), so its outline is fitted, here to the truth."""
    cameras, images, truth, solved = scene
    unexplained = replace(solved[0], type_evidence=TypeEvidence(unexplained=True))
    prior = replace(truth[0], id="T1")
    result = OutlineRefiner().refine([unexplained], images, cameras, priors=[prior])
    (refined,) = result.poses
    assert result.work.fits >= 1 and result.work.unexplained == 0
    assert refined.outline_px is not None
    assert math.hypot(refined.x - truth[0].x, refined.y - truth[0].y) < 0.15
    assert abs(refined.yaw_deg - truth[0].yaw_deg) < 0.6
