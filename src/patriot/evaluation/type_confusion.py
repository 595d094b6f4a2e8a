"""Which aircraft type a pipeline reports for each true aircraft: the type confusion matrix.

The pose metrics match estimates to truth within a class, so an aircraft reported as the wrong type
shows there as a miss plus a false aircraft. This matrix tells the two apart. Per time step, every
aircraft estimate is matched to the true aircraft by planar distance whatever its type (the
Hungarian method of :func:`patriot.evaluation.matching.gated_assignment`: as many pairs within
``gate_m`` as possible, then the least total distance); each matched pair counts once in
``counts[true type][reported type]``, each unmatched true aircraft once in ``missed[true type]`` and
each unmatched estimate once in ``false_aircraft[reported type]``. Only the aircraft classes take
part (people and equipment are left out on both sides).

>>> from patriot.records import DeckPose, PosesRecord
>>> truth = [PosesRecord(0, 0.0, None, [DeckPose("A", "e2", 0.0, 0.0, 0.0)])]
>>> estimates = [PosesRecord(0, 0.0, None, [DeckPose("7", "fa18", 0.4, 0.0, 0.0)])]
>>> type_confusion(truth, estimates, classes=("fa18", "e2")).counts["e2"]
{'fa18': 1, 'e2': 0}
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from patriot.evaluation.matching import gated_assignment, planar_distances
from patriot.records import PosesRecord


@dataclass
class TypeConfusion:
    """Counts over time steps: ``counts[true][reported]`` matched pairs, ``missed[true]`` true
    aircraft with no estimate within the gate, ``false_aircraft[reported]`` estimates with no true
    aircraft; every key is one of ``classes``. ``time_steps``: how many truth time steps were
    counted; ``gate_m``: the matching gate in metres."""

    classes: tuple[str, ...]
    counts: dict[str, dict[str, int]]
    missed: dict[str, int]
    false_aircraft: dict[str, int]
    time_steps: int
    gate_m: float

    @classmethod
    def empty(cls, classes: Sequence[str], gate_m: float = 5.0) -> TypeConfusion:
        names = tuple(classes)
        return cls(
            names,
            {t: dict.fromkeys(names, 0) for t in names},
            dict.fromkeys(names, 0),
            dict.fromkeys(names, 0),
            0,
            gate_m,
        )

    @property
    def matched(self) -> int:
        return sum(sum(row.values()) for row in self.counts.values())

    @property
    def correct(self) -> int:
        """Matched pairs reported as their true type (the diagonal)."""
        return sum(self.counts[name][name] for name in self.classes)

    def add(self, other: TypeConfusion) -> TypeConfusion:
        """The two sets of counts summed (same classes), e.g. over the scenarios of a suite."""
        if other.classes != self.classes:
            raise ValueError(f"type confusion: classes differ ({self.classes} vs {other.classes})")
        total = TypeConfusion.empty(self.classes, self.gate_m)
        for source in (self, other):
            for true_type, row in source.counts.items():
                for reported, n in row.items():
                    total.counts[true_type][reported] += n
            for name in self.classes:
                total.missed[name] += source.missed[name]
                total.false_aircraft[name] += source.false_aircraft[name]
            total.time_steps += source.time_steps
        return total

    def to_json(self) -> dict[str, Any]:
        return {
            "classes": list(self.classes),
            "counts": {t: dict(row) for t, row in self.counts.items()},
            "missed": dict(self.missed),
            "false_aircraft": dict(self.false_aircraft),
            "matched": self.matched,
            "correct": self.correct,
            "time_steps": self.time_steps,
            "gate_m": self.gate_m,
        }


def type_confusion(
    truth: Iterable[PosesRecord],
    estimates: Iterable[PosesRecord],
    *,
    classes: Sequence[str] | None = None,
    gate_m: float = 5.0,
) -> TypeConfusion:
    """Count true type × reported type over the time steps of ``truth`` (records matched to
    ``estimates`` by ``frame``; a truth step with no estimate record has every aircraft missed,
    an estimate step with no truth is not counted). ``classes``: the aircraft types (default
    :func:`patriot.assets.aircraft_classes`)."""
    if classes is None:
        from patriot.assets import aircraft_classes

        classes = aircraft_classes()
    names = set(classes)
    confusion = TypeConfusion.empty(classes, gate_m)
    by_frame = {record.frame: record for record in estimates}
    for record in truth:
        true_poses = [p for p in record.assets if p.class_name in names]
        estimate = by_frame.get(record.frame)
        guesses = [p for p in (estimate.assets if estimate else []) if p.class_name in names]
        distance = planar_distances(true_poses, guesses)
        pairs = gated_assignment(distance, distance <= gate_m) if true_poses and guesses else []
        for i, j in pairs:
            confusion.counts[true_poses[i].class_name][guesses[j].class_name] += 1
        matched_truth, matched_guesses = {i for i, _ in pairs}, {j for _, j in pairs}
        for i, pose in enumerate(true_poses):
            if i not in matched_truth:
                confusion.missed[pose.class_name] += 1
        for j, pose in enumerate(guesses):
            if j not in matched_guesses:
                confusion.false_aircraft[pose.class_name] += 1
        confusion.time_steps += 1
    return confusion
