"""Which start the outline refinement keeps: the pose's own fit, the tracker's prediction's, or a
turned one (the fits themselves are stubbed: test_outline_rendered.py fits real images)."""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from patriot.pipelines.outline import OutlineRefiner
from patriot.records import DeckPose

POSE = DeckPose("D0", "fa18", 100.0, 0.0, 30.0, 0.9, np.eye(3), wings="spread")
PRIOR = replace(POSE, id="T1", x=103.0, y=0.2, yaw_deg=30.4)


def _stub_fits(refiner: OutlineRefiner, fits: dict[tuple, tuple[DeckPose, int] | None]):
    """Make ``refiner`` fit each start (by its x, yaw) with POSE's wing state to the given (pose,
    inliers), recording those starts; a start with the other wing state is looked up by (x, yaw,
    wings) and recorded in ``refiner.other_wings_tried``."""
    tried = []
    refiner.other_wings_tried = []

    def refine_one(start, views, pose, scales=True):
        if pose.wings != POSE.wings:
            refiner.other_wings_tried.append((start.x, start.yaw_deg, pose.wings))
            return fits.get(refiner.other_wings_tried[-1])
        tried.append((start.x, start.yaw_deg))
        return fits.get(tried[-1])

    refiner._refine_one = refine_one
    return tried


def test_a_fit_that_agrees_with_the_prediction_is_kept_without_another():
    refiner = OutlineRefiner()
    fitted = replace(POSE, x=102.9, y=0.2, yaw_deg=30.3)
    tried = _stub_fits(refiner, {(100.0, 30.0): (fitted, 400)})
    assert refiner._refine_from_starts(POSE, [], PRIOR) is fitted
    assert tried == [(100.0, 30.0)]


def test_a_fit_far_from_the_prediction_is_checked_against_the_fit_from_it():
    """A start metres off can settle on a well-supported wrong place; the fit from the prediction
    is tried too and the one with more edge points within 1 px is kept."""
    refiner = OutlineRefiner()
    slid = replace(POSE, x=100.4, yaw_deg=30.1)  # trusted, but 2.6 m from the prediction
    from_prior = replace(POSE, x=103.05, y=0.2, yaw_deg=30.35)
    _stub_fits(refiner, {(100.0, 30.0): (slid, 300), (103.0, 30.4): (from_prior, 450)})
    assert refiner._refine_from_starts(POSE, [], PRIOR) is from_prior
    _stub_fits(refiner, {(100.0, 30.0): (slid, 500), (103.0, 30.4): (from_prior, 450)})
    assert refiner._refine_from_starts(POSE, [], PRIOR) is slid  # the better-supported fit wins
    _stub_fits(refiner, {(100.0, 30.0): (slid, 300)})
    assert refiner._refine_from_starts(POSE, [], PRIOR) is slid  # no fit from the prediction


def test_turned_starts_only_when_neither_the_pose_nor_the_prediction_fits():
    refiner = OutlineRefiner()
    turned = replace(POSE, yaw_deg=26.5)
    tried = _stub_fits(refiner, {(100.0, 26.0): (turned, 350)})
    assert refiner._refine_from_starts(POSE, [], PRIOR) is turned
    assert tried[:2] == [(100.0, 30.0), (103.0, 30.4)]
    assert sorted(yaw for _, yaw in tried[2:]) == [22.0, 26.0, 34.0, 38.0]


def test_a_weakly_supported_fit_does_not_overrule_the_prediction():
    """A partly hidden aircraft's outline fits a wrong pose as well as the right one: a fit that
    lands away from the prediction with fewer than ``min_inliers_to_overrule`` edge points is no
    correction, one with more is; a fit that agrees with the prediction stands on any support.
    Where only such weak fits were found, a pose near the prediction goes on without its heading,
    for the tracker to keep its own; one far from it is left for the tracker's gate."""
    refiner = OutlineRefiner()
    weak = refiner.config.min_inliers_to_overrule - 1
    locked_on = replace(POSE, x=103.6, y=0.3, yaw_deg=35.1)  # 0.6 m / 4.7° from the prediction
    near = replace(POSE, x=103.3)  # in position within 0.5 m of the prediction
    tried = _stub_fits(refiner, {(103.3, 30.0): (locked_on, weak)})
    contested = refiner._refine_from_starts(near, [], PRIOR)
    assert (contested.x, contested.y, contested.yaw_deg) == (near.x, near.y, None)
    assert contested.heading_contested and near.yaw_deg == 30.0
    assert tried == [(103.3, 30.0), (103.0, 30.4)]  # a fit was found: no turned starts
    _stub_fits(refiner, {(103.0, 30.4): (locked_on, weak)})
    assert refiner._refine_from_starts(POSE, [], PRIOR) is POSE  # 3 m off: left for the tracker
    _stub_fits(refiner, {(103.0, 30.4): (locked_on, weak + 1)})
    assert refiner._refine_from_starts(POSE, [], PRIOR) is locked_on
    assert refiner._refine_from_starts(POSE, [], None) is POSE  # nothing fits from the pose itself
    near = replace(POSE, x=103.1, y=0.25, yaw_deg=30.6)
    _stub_fits(refiner, {(100.0, 30.0): (locked_on, weak), (103.0, 30.4): (near, 60)})
    assert refiner._refine_from_starts(POSE, [], PRIOR) is near  # the weak one does not outvote it
    _stub_fits(refiner, {(100.0, 26.0): (locked_on, weak), (100.0, 34.0): (near, 60)})
    assert refiner._refine_from_starts(POSE, [], PRIOR) is near  # turned starts answer to it too
    assert refiner._refine_from_starts(POSE, [], None) is locked_on  # with no prediction, support decides


def test_a_heading_beyond_the_turns_is_swept_from_the_prediction():
    """Where nothing fits from the pose, the prediction or the ±4°/±8° turns (the encdec network
    15–30° off, and a young track's prediction with it), the prediction is turned by each of
    ``sweep_turns_deg`` and the best-supported fit kept; with no prediction, the pose is."""
    refiner = OutlineRefiner()
    prior = replace(PRIOR, yaw_deg=10.0)  # whole degrees: the stub matches starts exactly
    right = replace(POSE, x=103.1, y=0.2, yaw_deg=30.2)
    wrong = replace(right, yaw_deg=-6.3)
    tried = _stub_fits(refiner, {(103.0, 30.0): (right, 400), (103.0, -6.0): (wrong, 300)})
    assert refiner._refine_from_starts(POSE, [], prior) is right
    swept = sorted(yaw for x, yaw in tried if x == 103.0)
    assert swept == sorted([10.0] + [10.0 + turn for turn in refiner.config.sweep_turns_deg])
    assert max(abs(turn) for turn in refiner.config.sweep_turns_deg) >= 36  # encdec's AC102 is 33° off
    _stub_fits(refiner, {(100.0, 50.0): (right, 400)})
    assert refiner._refine_from_starts(POSE, [], None) is right  # no prediction: from the pose
    tried = _stub_fits(refiner, {})
    assert refiner._refine_from_starts(POSE, [], prior) is POSE  # nothing fits anywhere
    assert len(tried) == 2 + len(refiner.config.retry_turns_deg) + len(refiner.config.sweep_turns_deg)
    assert (100.0, 30.0 + refiner.config.sweep_turns_deg[-1]) not in tried  # swept from the prediction


def _views_from(*centres):
    """Stand-ins for OutlineView: only the camera centre is read by the ray slide."""
    return [SimpleNamespace(camera=SimpleNamespace(center=np.array([*c, 20.0]))) for c in centres]


def test_a_new_aircraft_slides_along_the_camera_ray():
    """With no prediction, where nothing fits from the pose or its turns, the pose is moved along
    the ray from its cameras (encdec's box-centre position is metres off along it), each shifted
    start turned by 0 and the retry turns, before the heading sweep; with a prediction it is not."""
    refiner = OutlineRefiner()
    views = _views_from((0.0, 0.0), (0.0, 0.0))  # the ray is +x at the pose (100, 0)
    right = replace(POSE, x=101.6, yaw_deg=25.8)
    tried = _stub_fits(refiner, {(101.5, 26.0): (right, 300)})
    assert refiner._refine_from_starts(POSE, views, None) is right
    shifts = len(refiner.config.new_aircraft_shifts_m)
    slid = tried[1 + len(refiner.config.retry_turns_deg) :]
    assert len(slid) == shifts * (1 + len(refiner.config.retry_turns_deg))  # and no sweep
    assert sorted({x for x, _ in slid}) == [97.0, 98.5, 101.5, 103.0]
    assert sorted({yaw for _, yaw in slid}) == [22.0, 26.0, 30.0, 34.0, 38.0]
    tried = _stub_fits(refiner, {(101.5, 26.0): (right, 300)})
    assert refiner._refine_from_starts(POSE, views, replace(PRIOR, x=101.0)) is POSE
    assert all(x in (100.0, 101.0) for x, _ in tried)  # a tracked aircraft: no slide


def test_a_pose_beside_a_track_gets_no_wide_search():
    """A pose with no prediction within the gate but one within ``duplicate_prior_m`` is taken for
    a second estimate of that aircraft: the pose and its retry turns only, no slide, no sweep."""
    refiner = OutlineRefiner()
    tried = _stub_fits(refiner, {})
    assert refiner._refine_from_starts(POSE, _views_from((0.0, 0.0)), None, beside_track=True) is POSE
    assert len(tried) == 1 + len(refiner.config.retry_turns_deg)


def test_where_the_solvers_wing_state_does_not_fit_the_other_is_tried_from_the_pose():
    """hrnet's wing call can be wrong (the built-in scenario's AC102 at frames 95-99, called folded:
    the folded model's fit held 29 % of its outline on edges, the spread one's 37 % with 450
    points): where the pose's own fit fails, the other wing state is fitted from the pose, once."""
    refiner = OutlineRefiner()
    folded = replace(POSE, x=100.05, yaw_deg=30.1, wings="folded")
    tried = _stub_fits(refiner, {(100.0, 30.0, "folded"): (folded, 450)})
    assert refiner._refine_from_starts(POSE, [], None) is folded  # POSE was called spread
    assert tried == [(100.0, 30.0)] and refiner.other_wings_tried == [(100.0, 30.0, "folded")]
    tried = _stub_fits(refiner, {(100.0, 30.0): (replace(POSE, x=100.05), 450)})
    refiner._refine_from_starts(POSE, [], None)
    assert tried == [(100.0, 30.0)] and refiner.other_wings_tried == []  # the own fit stood


def test_a_fit_with_hundreds_of_edge_points_needs_less_of_its_outline_on_edges():
    """A fit is supported with ``min_inlier_fraction`` of its outline within 1 px, or with the
    lower ``min_supported_fraction`` and at least ``min_supported_inliers`` such points (a far
    camera among the views pulls the fraction down); with fewer points, that fraction is not
    enough."""
    refiner = OutlineRefiner()
    cfg = refiner.config
    between = (cfg.min_supported_fraction + cfg.min_inlier_fraction) / 2

    def fit(fraction: float, inliers: int, points: int = 1000):
        return SimpleNamespace(inlier_fraction=fraction, inliers=inliers, points=points)

    assert refiner.supported(fit(cfg.min_inlier_fraction, 100))
    assert refiner.supported(fit(between, cfg.min_supported_inliers))
    assert not refiner.supported(fit(between, cfg.min_supported_inliers - 1))
    assert not refiner.supported(fit(cfg.min_supported_fraction - 0.01, 600))
    assert not refiner.supported(fit(0.9, 50, points=50))  # too few edge points found at all
