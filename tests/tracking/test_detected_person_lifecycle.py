"""The person birth rule of the people detector's boxes: a pipeline whose person boxes come from
the people detector tracks people by :data:`DETECTED_PERSON_LIFECYCLE`, and on a rendered crew
scene every person placed within 1 m of the renderer's truth with the birth evidence the rule
asks is reported within 1 m, without a false person."""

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
STEPS = 6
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


def placed(estimate, truth) -> dict[str, float]:
    """Truth people with a fused person pose of ``estimate`` within 1 m and confident enough to be
    a hit of a tentative track (:data:`DETECTED_PERSON_LIFECYCLE`'s birth confidence) → that
    pose's birth evidence (nats)."""
    floor = DETECTED_PERSON_LIFECYCLE.birth_confidence
    out = {}
    for person in (a for a in truth.assets if a.class_name == "person"):
        near = [
            p
            for p in estimate.poses
            if p.class_name == "person"
            and p.confidence >= floor
            and math.hypot(p.x - person.x, p.y - person.y) <= SPEC_M
        ]
        if near:
            out[person.id] = float(near[0].birth_evidence)
    return out


def test_every_person_placed_with_the_rules_evidence_is_reported_within_a_metre(crew_run):
    # a person placed at every step so far is due once his placements' evidence meets the rule:
    # confirm_hits of them favouring a person, or evidence_hits of them summing to confirm_evidence
    # over the last confirm_window steps; the two cameras' crew are due at their second step
    dataset, estimates, tracked = crew_run
    rule = DETECTED_PERSON_LIFECYCLE
    assert rule.confirm_evidence is not None and rule.evidence_hits < rule.confirm_hits < STEPS
    due_at = []
    for step in range(STEPS):
        truth = dataset.truth[tracked[step].frame]
        history = [placed(e, dataset.truth[e.frame]) for e in estimates[: step + 1]]
        due = set()
        for person in set.intersection(*(set(h) for h in history)):
            window = [h[person] for h in history][-rule.confirm_window :]
            favouring = sum(1 for nats in window if nats > 0.0)
            strong = len(history) >= rule.evidence_hits and sum(window) >= rule.confirm_evidence
            if favouring >= rule.confirm_hits or strong:
                due.add(person)
        found, ghosts = people_within(tracked[step], truth)
        assert due <= found and ghosts == 0
        if step < rule.evidence_hits - 1:  # nobody reported before the first confirming step
            assert not [a for a in tracked[step].assets if a.class_name == "person"]
        due_at.append(due)
    assert len(due_at[rule.evidence_hits - 1]) >= 2  # confirmed before the hits alone would
    assert len(due_at[-1]) >= 2


def test_the_rule_for_other_person_boxes_reports_fewer_person_steps_within_a_metre(crew_run):
    # the same estimates tracked by the rule for other person boxes (birth confidence 0.6): a crew
    # member whom the people detector scores 0.5-0.6 is reported later or not at all
    dataset, estimates, tracked = crew_run
    tracker = default_tracker()
    other = []
    for estimate in copy.deepcopy(estimates):
        reported = tracker.update(estimate.t, estimate.poses, estimate.unsolved)
        other.append(PosesRecord(estimate.frame, estimate.t, None, reported))

    def within(records) -> int:
        return sum(len(people_within(r, dataset.truth[r.frame])[0]) for r in records)

    assert within(other) < within(tracked)
