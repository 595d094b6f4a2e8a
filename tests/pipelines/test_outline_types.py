"""The outline as type evidence, on the renderer's own images: an aircraft fitted as its own type
and as its rivals, its own type must win; and the pipeline's outline stage with the comparison on."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from patriot.pipelines.oracle import OraclePipeline
from patriot.pipelines.outline import OutlineConfig, OutlineRefiner
from patriot.pipelines.outline_stage import refine_estimate_poses
from patriot.pipelines.outline_types import OutlineScore, compared_types, outline_log_likelihoods
from patriot.pipelines.outline_types_config import OutlineTypesConfig
from patriot.pipelines.runner import process_step
from patriot.pipelines.solving import estimate_from_keypoints
from patriot.records import DeckPose, TypeEvidence, TypeFit
from patriot.tracking import DeckTracker, TrackerConfig

ON = OutlineConfig(types=OutlineTypesConfig(enabled=True), workers=1)


@pytest.fixture(scope="module")
def scene(outline_scene):
    return outline_scene


def _pushed(truth: DeckPose, dx: float, dy: float, dyaw: float) -> DeckPose:
    return replace(truth, x=truth.x + dx, y=truth.y + dy, yaw_deg=truth.yaw_deg + dyaw)


def _unsure(pose: DeckPose) -> DeckPose:
    """The pose as the solver gives it where it fitted all three types to its keypoints."""
    fits = tuple(TypeFit(name, str(pose.wings), (1.0,), 1.0, 1) for name in ("fa18", "e2", "mh60"))
    return replace(pose, type_evidence=TypeEvidence(votes=(("fa18", 0.5),), fits=fits))


def _outline_fits(pose: DeckPose) -> dict[str, float]:
    assert pose.type_evidence is not None
    return {fit.class_name: fit.log_likelihood for fit in pose.type_evidence.outline_fits}


def test_each_rendered_aircraft_fits_its_own_type_best(scene):
    """The two F/A-18s of the frame, started 0.2 m and 0.8° off, fitted as F/A-18, E-2 and MH-60:
    the F/A-18 scores 0 (the best), each rival at least 1 nat worse (a third of the cap: the
    rivals' outlines lie on the F/A-18's edges only where the shapes share a line)."""
    cameras, images, truth = scene
    starts = [_unsure(_pushed(truth[0], 0.2, -0.1, 0.8)), _unsure(_pushed(truth[1], -0.15, 0.2, -0.6))]
    stages: dict[str, float] = {}
    counts: dict[str, int] = {}
    refined = refine_estimate_poses(OutlineRefiner(ON), starts, images, cameras, stages, None, counts)
    assert counts["outline_type_fits"] == 2 * 3
    for pose in refined:
        scores = _outline_fits(pose)
        assert set(scores) == {"fa18", "e2", "mh60"}
        assert scores["fa18"] == 0.0
        assert max(scores["e2"], scores["mh60"]) <= -1.0, scores
        assert min(scores.values()) >= -ON.types.max_log_odds


def test_the_comparison_leaves_the_pose_as_the_refinement_gave_it(scene):
    cameras, images, truth = scene
    start = [_unsure(_pushed(truth[0], 0.2, -0.1, 0.8))]
    off = OutlineRefiner(OutlineConfig(workers=1))
    (plain,) = refine_estimate_poses(off, start, images, cameras, {})
    (compared,) = refine_estimate_poses(OutlineRefiner(ON), start, images, cameras, {})
    assert (compared.x, compared.y, compared.yaw_deg) == (plain.x, plain.y, plain.yaw_deg)
    assert plain.type_evidence.outline_fits == ()  # off by default: no rival fits
    assert len(compared.type_evidence.outline_fits) == 3


def test_a_sure_track_fits_no_rivals_and_the_budget_bounds_the_comparison(scene):
    cameras, images, truth = scene
    sure = [_pushed(truth[0], 0.2, -0.1, 0.8)]  # no solver fits, no prior naming candidates
    counts: dict[str, int] = {}
    (pose,) = refine_estimate_poses(OutlineRefiner(ON), sure, images, cameras, {}, None, counts)
    assert counts["outline_type_fits"] == 0 and (
        pose.type_evidence is None or not pose.type_evidence.outline_fits
    )
    tight = replace(ON, max_fits_per_step=3)  # the refinement's own fit leaves 2: three types do not fit
    counts = {}
    (pose,) = refine_estimate_poses(
        OutlineRefiner(tight), [_unsure(sure[0])], images, cameras, {}, None, counts
    )
    assert counts["outline_fits"] >= 1 and counts["outline_type_fits"] == 0
    assert pose.type_evidence.outline_fits == ()


def test_a_prediction_unsure_of_its_type_names_the_rivals():
    pose = DeckPose(id="", class_name="fa18", x=0.0, y=0.0, yaw_deg=0.0)
    prior = replace(pose, type_candidates=("fa18", "e2"))
    assert compared_types(pose, prior) == ["fa18", "e2"]
    assert compared_types(pose, None) == []
    assert compared_types(replace(pose, class_name="tractor"), None) == []


def _score(name: str, searched: int, residuals_px) -> OutlineScore:
    config = OutlineTypesConfig()
    residuals = np.asarray(residuals_px, float)
    costs = np.minimum((residuals / config.sigma_px) ** 2, config.outlier_sigmas**2)
    return OutlineScore(name, "folded", searched, costs, int(np.sum(np.abs(residuals) <= 1)), 0.0)


def test_the_log_likelihood_is_the_mean_robust_cost_over_the_independent_points():
    """200 points each: all on the edge (cost 0) against half of them 0.5 px off (cost 1 each, mean
    ½): −½ · (200 / 10) · ½ = −5 nats, capped at −3; a quarter off: −2.5 nats, under the cap."""
    config = OutlineTypesConfig()
    fits = outline_log_likelihoods(
        [_score("fa18", 200, [0.0] * 200), _score("e2", 200, [0.0] * 100 + [0.5] * 100)], config
    )
    assert {f.class_name: f.log_likelihood for f in fits} == {"fa18": 0.0, "e2": -config.max_log_odds}
    fits = outline_log_likelihoods(
        [_score("fa18", 200, [0.0] * 200), _score("mh60", 200, [0.0] * 150 + [0.5] * 50)], config
    )
    assert {f.class_name: f.log_likelihood for f in fits}["mh60"] == pytest.approx(-2.5, abs=1e-12)


def test_points_without_an_edge_count_as_outliers_and_a_longer_outline_is_not_penalised():
    """A type whose 300 points all lie on edges scores as one whose 200 do (per point, not summed);
    one with 100 of 200 points finding no edge pays the outlier cost (4) on those: capped."""
    config = OutlineTypesConfig()
    fits = outline_log_likelihoods(
        [_score("e2", 300, [0.0] * 300), _score("fa18", 200, [0.0] * 200), _score("mh60", 200, [0.0] * 100)],
        config,
    )
    scores = {f.class_name: f.log_likelihood for f in fits}
    assert scores["e2"] == 0.0 and scores["fa18"] == 0.0
    assert scores["mh60"] == -config.max_log_odds
    assert outline_log_likelihoods([_score("fa18", 200, [0.0] * 200)], config) == []  # nothing compared


class OutlinedOracle:
    """The oracle's true keypoints (0.5 px noise) through the keypoint pipelines' solve and outline
    stage (:func:`patriot.pipelines.solving.estimate_from_keypoints`), seeded by the tracker."""

    needs_images = True
    uses_track_hints = True
    name = "oracle+outline"

    def __init__(self, config: OutlineConfig):
        self.oracle = OraclePipeline(noise_px=0.5, solver="deck")
        self.refiner = OutlineRefiner(config)

    def process(self, frame_set, cameras, images=None, hints=None):
        stages: dict[str, float] = {}
        keypoints = self.oracle.keypoints(frame_set)
        return estimate_from_keypoints(
            frame_set, cameras, keypoints, "deck", stages, priors=hints, images=images, outline=self.refiner
        )


def _track_steps(clip, config: OutlineConfig, steps: int):
    """The clip's one frame fed ``steps`` times (0.1 s apart) through :class:`OutlinedOracle` and a
    tracker: (the last step's result, the tracker's aircraft tracks)."""
    frame = clip.frames()[0]
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True, high_confidence=0.3))
    pipeline = OutlinedOracle(config)
    for step in range(steps):
        result = process_step(replace(frame, t=frame.t + 0.1 * step), clip.camera_by_name, pipeline, tracker)
    return result, [track for track in result.tracked.assets if track.class_name in ("fa18", "e2", "mh60")]


def test_the_pipeline_fits_the_rivals_of_new_aircraft_and_their_belief_grows_faster(outline_clip):
    """Two F/A-18s at the first step: no track seeds them, so the solver fits all three types to
    their keypoints and, with the comparison on, the outline stage fits all three meshes too; the
    fused poses carry outline fits with the F/A-18 best, and both new tracks are F/A-18s more
    surely than with the comparison off (the same keypoints, the same votes, the same keypoint
    fits)."""
    result, tracks_on = _track_steps(outline_clip, ON, 1)
    assert result.estimate.stage_counts["outline_type_fits"] >= 2 * 3
    outlined = [p for p in result.estimate.poses if p.type_evidence and p.type_evidence.outline_fits]
    assert len(outlined) == 2
    for pose in outlined:
        assert _outline_fits(pose)["fa18"] == 0.0
    off, tracks_off = _track_steps(outline_clip, OutlineConfig(workers=1), 1)
    assert "outline_type_fits" not in off.estimate.stage_counts
    assert len(tracks_on) == len(tracks_off) == 2
    for on, off in zip(
        sorted(tracks_on, key=lambda t: t.x), sorted(tracks_off, key=lambda t: t.x), strict=True
    ):
        assert on.class_name == off.class_name == "fa18"
        assert on.type_confidence > off.type_confidence
        assert 1.0 - on.type_confidence < 0.5 * (
            1.0 - off.type_confidence
        )  # the rivals' share halved at least


def test_a_mismatched_outline_compares_every_type_only_when_asked():
    pose = DeckPose(id="", class_name="mh60", x=0.0, y=0.0, yaw_deg=0.0)
    assert compared_types(pose, None, mismatched=True) == ["mh60", "e2", "fa18"]
    assert compared_types(pose, None, mismatched=False) == []
    assert OutlineTypesConfig().compare_mismatched is False


def test_a_rival_the_solver_fitted_is_also_started_from_its_own_keypoint_solve(scene):
    """The second F/A-18 solved as an 'E-2' 2 m away and 6° turned: each type is fitted from the
    refined pose and from its own keypoint solve (the refinement moved the pose off the F/A-18's
    solve, so that is a second start too; the wing state is known: one model), four fits; the
    F/A-18 still wins by at least 1 nat."""
    cameras, images, truth = scene
    pose = _pushed(truth[1], -0.15, 0.2, -0.6)
    fits = (
        TypeFit("fa18", str(pose.wings), (1.0,), 1.0, 1, (pose.x, pose.y, pose.yaw_deg)),
        TypeFit("e2", str(pose.wings), (1.0,), 1.0, 1, (pose.x + 2.0, pose.y, pose.yaw_deg + 6.0)),
    )
    unsure = replace(pose, type_evidence=TypeEvidence(votes=(("fa18", 0.5),), fits=fits))
    counts: dict[str, int] = {}
    off = OutlineRefiner(OutlineConfig(workers=1))
    (refined,) = refine_estimate_poses(off, [unsure], images, cameras, {})
    (compared,) = refine_estimate_poses(OutlineRefiner(ON), [unsure], images, cameras, {}, None, counts)
    moved = abs(refined.x - pose.x) > 0.05 or abs(refined.yaw_deg - pose.yaw_deg) > 0.2
    assert moved  # the refinement moved the pose: the F/A-18's own solve is a second start
    assert counts["outline_type_fits"] == 2 + 2
    scores = _outline_fits(compared)
    assert scores["fa18"] == 0.0 and scores["e2"] <= -1.0


def test_no_evidence_where_the_best_types_fit_is_not_supported():
    """From a start too far off, one type's outline partly locked onto edges (unsupported) against
    the others' failed fits: no type is told from another, so nothing is handed on."""
    config = OutlineTypesConfig()
    partial = replace(_score("e2", 600, [0.0] * 200), supported=False)
    failed = OutlineScore("mh60", "folded", 800, np.zeros(0), 0, float("inf"), False)
    assert outline_log_likelihoods([partial, failed], config) == []
    supported = replace(partial, supported=True)
    assert {f.class_name: f.log_likelihood for f in outline_log_likelihoods([supported, failed], config)} == {
        "e2": 0.0,
        "mh60": -config.max_log_odds,
    }
