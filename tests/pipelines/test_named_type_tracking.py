"""A parked aircraft one camera's detector keeps naming another type, tracked over 4 s: the steps
it is seen by that camera alone must not move it (one track, at the true pose, no ID switch by
py-motmetrics), whatever model the detector's class would pick."""

from __future__ import annotations

import math

import numpy as np

from patriot.assets import load_aircraft
from patriot.geometry.pose import observe_keypoints
from patriot.pipelines.solving import solve_keypoint_sets
from patriot.records import DeckPose, Keypoints, PosesRecord
from patriot.tracking import DeckTracker, TrackerConfig
from patriot.tracking.metrics import tracking_metrics


def test_a_parked_fa18_one_camera_calls_an_e2_keeps_one_track_at_its_pose(rig, rng):
    """A folded F/A-18 seen by two cameras (keypoints with 1 px noise) at 5 steps a second: the
    first camera's detector names it an E-2 at every step, the second camera sees it at every
    other step only (and names it right). Every step's track is the F/A-18 within 0.2 m and 1°
    of the truth, one track id throughout (0 ID switches at motmetrics' 1 m gate)."""
    truth = DeckPose("AC0", "fa18", 150.0, 10.0, 30.0, wings="folded")
    model = load_aircraft("fa18").points("folded")
    cameras = {c.name: c for c in rig}
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True, high_confidence=0.3))
    truth_records, tracked_records = [], []
    for step in range(20):
        t = step / 5.0
        views = observe_keypoints(
            rig, model, truth.x, truth.y, math.radians(truth.yaw_deg), noise_px=1.0, rng=rng, min_visible=8
        )
        assert len(views) >= 2
        first, second = views[0], views[1]
        sets = [Keypoints(first.camera.name, "e2", np.nan_to_num(first.pixels), 0.7 * first.weights, "a#0")]
        if step % 2 == 0:
            sets.append(
                Keypoints(
                    second.camera.name, "fa18", np.nan_to_num(second.pixels), 0.7 * second.weights, "b#0"
                )
            )
        fused, _ = solve_keypoint_sets(sets, cameras, priors=tracker.predictions(t))
        for index, pose in enumerate(fused):
            pose.id = f"D{index}"
        reported = tracker.update(t, fused)
        assert len(reported) == 1, f"step {step}: {[(p.class_name, p.x, p.y) for p in reported]}"
        (track,) = reported
        assert track.class_name == "fa18", f"step {step}"
        assert math.hypot(track.x - truth.x, track.y - truth.y) < 0.2, f"step {step}: {track.x}, {track.y}"
        assert abs(track.yaw_deg - truth.yaw_deg) < 1.0, f"step {step}: {track.yaw_deg}"
        truth_records.append(PosesRecord(step, t, None, [truth]))
        tracked_records.append(PosesRecord(step, t, None, reported))
    report = tracking_metrics(truth_records, tracked_records, gate_m=1.0)
    assert report["id_switches"] == 0 and report["matches"] == 20
