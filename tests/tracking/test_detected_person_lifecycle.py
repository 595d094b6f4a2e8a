"""The person birth rule of the people detector's boxes: a pipeline whose person boxes come from
the people detector tracks people by :data:`DETECTED_PERSON_LIFECYCLE`, and on a rendered crew
scene every person placed within 1 m of the renderer's truth at three steps is reported within
1 m at the third, without a false person."""

from __future__ import annotations

import copy
import math

import pytest

from patriot.data.rendered import RenderedDataset
from patriot.evaluation.matching import match_frame
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import default_tracker, person_lifecycle, process_step
from patriot.records import PosesRecord
from patriot.tracking.lifecycle import DETECTED_PERSON_LIFECYCLE, PERSON_LIFECYCLE
from tests.models.tiny import write_tiny_weights
from tests.pipelines.test_people_stage import tiny_people_weights

SCENARIO = "src/patriot/synth/scenarios/validation/val_crew_tow_bow.json"
CAMERAS = ("pano_1", "pano_2", "fixed_fwd")  # the cameras that see its four crew
STEPS = 4
SPEC_M = 1.0  # the people target: within 1 m
GATE_M = 5.0  # the evaluation's matching gate (false people: unmatched within it)


def test_a_pipeline_with_the_people_detector_tracks_people_by_its_rule(tmp_path, monkeypatch):
    weights = write_tiny_weights(tmp_path / "weights")
    monkeypatch.setenv("PATRIOT_WEIGHTS", str(weights))
    without = build_pipeline("hrnet", device="cpu")
    assert without.detector.people is None and person_lifecycle(without) is PERSON_LIFECYCLE
    tiny_people_weights(weights / "people.pt")
    with_people = build_pipeline("hrnet", device="cpu")
    assert person_lifecycle(with_people) is DETECTED_PERSON_LIFECYCLE
    assert default_tracker(with_people).config.lifecycles["person"] is DETECTED_PERSON_LIFECYCLE
    assert default_tracker().config.lifecycles["person"] is PERSON_LIFECYCLE
    assert person_lifecycle(build_pipeline("oracle")) is PERSON_LIFECYCLE
    # a looser birth confidence is paid for with a hit fewer than the other rule, not more
    assert DETECTED_PERSON_LIFECYCLE.birth_confidence < PERSON_LIFECYCLE.birth_confidence
    assert DETECTED_PERSON_LIFECYCLE.max_coast_s == PERSON_LIFECYCLE.max_coast_s


@pytest.fixture(scope="module")
def crew_run(tmp_path_factory):
    """The validation crew scene's first time steps at full size, tracked by the shipped ``hrnet``
    pipeline with the shipped people detector → (dataset, the estimates, the tracked records)."""
    from patriot.cli import main
    from tests.egl import skip_without_egl

    skip_without_egl()
    out = tmp_path_factory.mktemp("render") / "crew"
    argv = ["render", SCENARIO, "--out", str(out), "--max-frames", str(STEPS), "--quiet"]
    assert main([*argv, "--cameras", *CAMERAS]) == 0
    dataset = RenderedDataset(out)
    pipeline = build_pipeline("hrnet", outline=False, device="cpu", share_detections=False)
    assert pipeline.detector.people is not None, "the shipped people.pt is missing"
    tracker = default_tracker(pipeline)
    estimates, tracked = [], []
    for frame_set in dataset.frames():
        step = process_step(frame_set, dataset.camera_by_name, pipeline, tracker)
        estimates.append(copy.deepcopy(step.estimate))
        tracked.append(step.tracked)
    return dataset, estimates, tracked


def people_within(record, truth) -> tuple[set[str], int]:
    """(truth people with a reported person within 1 m, reported people that match no truth
    person: false people, as the evaluation counts them, one-to-one within its 5 m gate)."""
    people = [a for a in record.assets if a.class_name == "person"]
    crew = [a for a in truth.assets if a.class_name == "person"]
    found = {c.id for c in crew if any(math.hypot(c.x - p.x, c.y - p.y) <= SPEC_M for p in people)}
    return found, len(people) - len(match_frame(crew, people, GATE_M))


def placed(estimate, truth) -> set[str]:
    """Truth people with a fused person pose of ``estimate`` within 1 m."""
    return people_within(PosesRecord(estimate.frame, estimate.t, None, estimate.poses), truth)[0]


def test_every_person_placed_at_three_steps_is_reported_within_a_metre_at_the_third(crew_run):
    dataset, estimates, tracked = crew_run
    for record in tracked[:2]:  # confirmed by the third hit: nobody reported before it
        assert not [a for a in record.assets if a.class_name == "person"]
    for step in range(2, STEPS):
        truth = dataset.truth[tracked[step].frame]
        hit_thrice = set.intersection(
            *(placed(e, dataset.truth[e.frame]) for e in estimates[step - 2 : step + 1])
        )
        found, ghosts = people_within(tracked[step], truth)
        assert len(hit_thrice) >= 3  # the scene's four crew, one placed > 1 m off at first
        assert hit_thrice <= found and ghosts == 0


def test_the_rule_for_other_person_boxes_leaves_a_detected_person_unreported(crew_run):
    # the same estimates tracked by the rule for other person boxes: a crew member whom one camera
    # sees at the people detector's usual scores (0.4–0.5) never reaches its birth confidence
    dataset, estimates, _ = crew_run
    tracker = default_tracker()
    for estimate in copy.deepcopy(estimates):
        reported = tracker.update(estimate.t, estimate.poses, estimate.unsolved)
    truth = dataset.truth[estimates[-1].frame]
    found, _ = people_within(PosesRecord(estimates[-1].frame, estimates[-1].t, None, reported), truth)
    assert len(found) < 4
