"""Keypoint pixel errors per keypoint name, against offsets known by construction."""

from __future__ import annotations

import numpy as np
import pytest

from patriot.evaluation.keypoint_metrics import keypoint_pixel_errors
from patriot.records import Keypoints


def aircraft_keypoints(rng, centre, camera="pano_1", n=17):
    xy = np.asarray(centre) + rng.uniform(-120, 120, (n, 2))
    return Keypoints(camera, "fa18", xy, np.ones(n), asset_id=None)


def test_per_keypoint_errors_match_numpy_and_instances_are_matched_by_position(fa18, rng):
    names = list(fa18.keypoint_names)
    truth, estimates, offsets = [], [], {name: [] for name in names}
    for frame in range(6):
        a = aircraft_keypoints(rng, (400, 500))
        b = aircraft_keypoints(rng, (1300, 520))
        a.confidence[3] = 0.0  # occluded in the truth: never scored
        truth += [(frame, a), (frame, b)]
        for t in (b, a):  # estimates in the other order: matching must not rely on it
            noise = rng.normal(0, 0.7, t.xy.shape)
            confidence = np.ones(len(names))
            confidence[5] = 0.0 if frame % 2 else 1.0  # the estimate misses wingtip_right half the time
            estimates.append((frame, Keypoints(t.camera, "fa18", t.xy + noise, confidence, asset_id="7")))
            for k, name in enumerate(names):
                if t.confidence[k] > 0 and confidence[k] > 0:
                    offsets[name].append(float(np.hypot(*noise[k])))
    # A far-away false detection and a truth instance in another camera with no estimate.
    estimates.append((0, aircraft_keypoints(rng, (3000, 3000))))
    truth.append((0, aircraft_keypoints(rng, (500, 500), camera="pano_2")))

    result = keypoint_pixel_errors(truth, estimates, names)
    assert result["instances"] == {"truth": 13, "estimated": 13, "matched": 12}
    for name in names:  # the report rounds to 4 decimals: 5e-5 from the reference at most
        stats = result["keypoints"][name]
        assert stats["n"] == len(offsets[name])
        assert stats["median_px"] == pytest.approx(np.median(offsets[name]), abs=1e-4)
        assert stats["p95_px"] == pytest.approx(np.percentile(offsets[name], 95), abs=1e-4)
    assert result["keypoints"][names[3]]["n"] == 6  # only instance b is visible there
    assert result["keypoints"][names[5]]["missed"] == 6  # 3 odd frames x 2 instances
    pooled = [e for values in offsets.values() for e in values]
    assert result["all"]["median_px"] == pytest.approx(np.median(pooled), abs=1e-4)


def test_wrong_keypoint_count_is_an_error(fa18, rng):
    bad = Keypoints("pano_1", "fa18", np.zeros((5, 2)), np.ones(5))
    with pytest.raises(ValueError, match="5 points, expected 17"):
        keypoint_pixel_errors([(0, bad)], [], fa18.keypoint_names)


def test_one_visible_keypoint_is_matched_by_the_box_scale(fa18, rng):
    names = list(fa18.keypoint_names)
    confidence = np.zeros(17)
    confidence[0] = 1.0
    truth = Keypoints(
        "pano_1", "fa18", rng.uniform(0, 900, (17, 2)), confidence, box=np.array([0, 0, 300, 200])
    )
    estimate = Keypoints("pano_1", "fa18", truth.xy + np.array([3.0, 4.0]), np.ones(17))
    result = keypoint_pixel_errors([(0, truth)], [(0, estimate)], names)
    assert result["keypoints"]["nose"] == {"n": 1, "missed": 0, "median_px": 5.0, "p95_px": 5.0}
    assert result["all"]["n"] == 1
