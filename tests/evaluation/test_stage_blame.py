"""benchmarks/stage_blame.py names the first stage of the hrnet pipeline that lost an aircraft
time step: checked on its rules and box matching, and on a small render where one stage is made
to fail (the detector's boxes of one aircraft dropped; every keypoint moved off its place)."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import torchvision

from patriot.cli import main
from patriot.data.rendered import RenderedDataset
from patriot.pipelines.registry import build_pipeline
from patriot.records import Detections, Keypoints
from tests.egl import skip_without_egl

ROOT = Path(__file__).resolve().parents[2]
torch.set_num_threads(1)  # see tests/models/conftest.py


@pytest.fixture(scope="module")
def blame():
    path = ROOT / "benchmarks" / "stage_blame.py"
    spec = importlib.util.spec_from_file_location("stage_blame", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["stage_blame"] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


def test_the_stages_are_tried_in_pipeline_order(blame):
    def step(views, solved=False, refined=False, tracked=False):
        return blame.AircraftStep("s", 0, "A", "fa18", "spread", views, solved, refined, tracked)

    good = blame.CameraView("c1", "fa18", 0.8, 1.0)
    far = blame.CameraView("c2", "fa18", 0.8, 12.0)
    wrong = blame.CameraView("c3", "e2", 0.8, 1.0)
    missed = blame.CameraView("c4", None, None, None)
    assert blame.first_failed_stage(step([good], True, True, True)) is None
    assert blame.first_failed_stage(step([])) == "unseen"
    assert blame.first_failed_stage(step([missed, wrong])) == "detector"
    assert blame.first_failed_stage(step([far, wrong, missed])) == "keypoints"
    assert blame.first_failed_stage(step([far, good])) == "solver"
    assert blame.first_failed_stage(step([far, good]), keypoint_px=0.5) == "keypoints"  # 1 px > 0.5 px
    assert blame.first_failed_stage(step([good], solved=True)) == "outline"
    assert blame.first_failed_stage(step([good], solved=True, refined=True)) == "tracker"


def test_boxes_match_one_to_one_from_half_overlap(blame):
    truth = np.array([[0, 0, 10, 10], [100, 100, 120, 110]], float)
    # the second truth box overlaps its detection by 180/250 = 0.72 (intersection 18 × 10, union
    # 200 + 230 - 180); the first's best is
    # [5, 0, 15, 10], 50/150 = 1/3 < 0.5, so it stays unmatched
    detected = np.array([[102, 100, 125, 110], [5, 0, 15, 10]], float)
    pairs = blame.box_matches(truth, detected)
    assert [(i, j) for i, j, _ in pairs] == [(1, 0)]
    assert pairs[0][2] == pytest.approx(180 / 250, abs=1e-12)  # float64 IoU of small integers


def test_a_visible_keypoint_the_network_lacks_counts_as_infinitely_off(blame):
    truth = np.zeros((3, 2))
    found = Keypoints("c", "fa18", np.array([[1.0, 0.0], [0.0, 2.0], [5.0, 5.0]]), np.array([0.9, 0.9, 0.0]))
    visible = np.array([True, True, True])
    assert blame.keypoint_median_px(truth, visible, found) == pytest.approx(2.0)  # of 1, 2, inf
    assert math.isinf(blame.keypoint_median_px(truth, np.array([True, False, True]), found))
    assert math.isinf(blame.keypoint_median_px(truth, visible, None))


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    out = tmp_path_factory.mktemp("render") / "clip"
    skip_without_egl()
    argv = ["render", "two-aircraft-occlusion", "--out", str(out), "--scale", "0.5", "--max-frames", "2"]
    assert main([*argv, "--cameras", "pano_2", "pano_3", "fixed_fwd", "--quiet"]) == 0
    return RenderedDataset(out)


@pytest.fixture(scope="module")
def unaltered(blame, clip):
    return {(s.frame, s.asset_id): s for s in blame.blame_dataset(clip, "clip")}


# the F/A-18 with folded wings, in spec in the unaltered run from its second step (at the first,
# before any track, its group is fitted as every type and the joint solve may take a rival's pose)
TARGET = "AC101"


def test_dropping_one_aircrafts_boxes_is_put_on_the_detector(blame, clip, unaltered):
    assert unaltered[(clip.frames()[-1].frame, TARGET)].tracked_in_spec
    target_boxes = [b for f in clip.frames() for b in f.boxes if b.asset_id == TARGET]

    def without_target(found: dict[str, Detections]) -> dict[str, Detections]:
        out = {}
        for camera, detections in found.items():
            truth = np.array([b.bbox for b in target_boxes if b.camera == camera]).reshape(-1, 4)
            # every box that overlaps the aircraft at all (torchvision's IoU > 0), not only the
            # ones a match would take: a box of half the aircraft also gives its keypoints
            overlap = torchvision.ops.box_iou(
                torch.as_tensor(truth, dtype=torch.float64),
                torch.as_tensor(detections.boxes.reshape(-1, 4), dtype=torch.float64),
            ).numpy()
            out[camera] = detections[~(overlap > 0).any(axis=0)]
        return out

    steps = blame.blame_dataset(clip, "clip", alter_detections=without_target)
    target = [s for s in steps if s.asset_id == TARGET]
    assert len(target) == len(clip.frames())
    assert [blame.first_failed_stage(s) for s in target] == ["detector"] * len(target)


def test_moving_every_keypoint_is_put_on_the_keypoints(blame, clip, unaltered):
    pipeline = build_pipeline("hrnet", solver="deck", seed=0)
    estimate = pipeline._estimate
    shift = np.array([40.0, -40.0])  # px; the visible keypoints' median error becomes ≈ 56 px

    def moved(crops):
        return {key: (xy + shift, conf, box) for key, (xy, conf, box) in estimate(crops).items()}

    pipeline._estimate = moved
    steps = blame.blame_dataset(clip, "clip", pipeline=pipeline)
    for s in steps:
        before = unaltered[(s.frame, s.asset_id)]
        expected = "keypoints" if before.right_class_views() else "detector"
        assert blame.first_failed_stage(s) == expected, (s.frame, s.asset_id)
    assert any(blame.first_failed_stage(s) == "keypoints" for s in steps)


def test_the_notes_say_which_weights_ran(blame, monkeypatch, tmp_path):
    monkeypatch.delenv("PATRIOT_WEIGHTS", raising=False)
    assert blame.weights_note() == "Weights: the shipped ones."
    monkeypatch.setenv("PATRIOT_WEIGHTS", str(tmp_path))
    assert blame.weights_note() == f"Weights: $PATRIOT_WEIGHTS={tmp_path}."
