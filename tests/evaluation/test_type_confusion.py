"""The aircraft type confusion matrix against counts made by hand on a small truth/estimate set."""

from __future__ import annotations

import pytest

from patriot.evaluation.type_confusion import TypeConfusion, type_confusion
from patriot.records import DeckPose, PosesRecord

CLASSES = ("fa18", "e2", "mh60")


def step(frame, *poses):
    return PosesRecord(frame, frame * 0.2, None, [DeckPose(i, c, x, y, 0.0) for i, c, x, y in poses])


TRUTH = [
    step(0, ("A", "fa18", 0, 0), ("B", "e2", 50, 0), ("C", "mh60", 100, 0)),
    step(1, ("A", "fa18", 1, 0), ("B", "e2", 51, 0), ("C", "mh60", 101, 0)),
    step(2, ("A", "fa18", 2, 0), ("B", "e2", 52, 0), ("C", "mh60", 102, 0)),  # no estimate record
    step(3, ("D", "fa18", 0, 0)),
]
ESTIMATES = [
    # A right; B reported as an F/A-18; nothing near C; an E-2 where there is none
    step(0, ("1", "fa18", 0.5, 0), ("2", "fa18", 50.3, 0), ("3", "e2", 200, 0)),
    # all three right (C 3 m off, inside the 5 m gate); a person estimate takes no part
    step(1, ("1", "fa18", 1, 0.2), ("2", "e2", 51, 0), ("4", "mh60", 104, 0), ("P", "person", 150, 0)),
    # D: the E-2 estimate 0.2 m away is its only one within the gate; the F/A-18 5.5 m away is false
    step(3, ("1", "fa18", 5.5, 0), ("5", "e2", 0.2, 0)),
    step(9, ("1", "fa18", 0, 0)),  # no truth at this step: not counted
]


def test_counts_match_the_hand_count():
    confusion = type_confusion(TRUTH, ESTIMATES, classes=CLASSES)
    # counted by hand from the comments above
    assert confusion.counts == {
        "fa18": {"fa18": 2, "e2": 1, "mh60": 0},  # A at 0 and 1; D at 3 as an E-2
        "e2": {"fa18": 1, "e2": 1, "mh60": 0},  # B at 0 as an F/A-18, at 1 right
        "mh60": {"fa18": 0, "e2": 0, "mh60": 1},  # C at 1
    }
    assert confusion.missed == {"fa18": 1, "e2": 1, "mh60": 2}  # step 2 misses all; C at 0
    assert confusion.false_aircraft == {"fa18": 1, "e2": 1, "mh60": 0}  # the 5.5 m F/A-18; the E-2 at 200 m
    assert confusion.time_steps == 4
    assert confusion.matched == 6 and confusion.correct == 4
    record = confusion.to_json()
    assert record["counts"]["e2"]["fa18"] == 1 and record["classes"] == list(CLASSES)


def test_sums_add_up_over_scenarios_and_refuse_other_classes():
    one = type_confusion(TRUTH, ESTIMATES, classes=CLASSES)
    two = one.add(one)
    assert two.counts["fa18"]["fa18"] == 4 and two.missed["mh60"] == 4 and two.time_steps == 8
    assert one.counts["fa18"]["fa18"] == 2  # the operands are left as they were
    with pytest.raises(ValueError, match="classes differ"):
        one.add(TypeConfusion.empty(("fa18",)))


def test_a_step_without_aircraft_counts_nothing_but_the_step():
    confusion = type_confusion([step(0)], [step(0, ("P", "person", 0, 0))], classes=CLASSES)
    assert confusion.matched == 0 and sum(confusion.false_aircraft.values()) == 0
    assert confusion.time_steps == 1
