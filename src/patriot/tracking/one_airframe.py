"""One airframe is one aircraft: the deck tracker's footprint rules (``TrackerConfig.footprint_rules``).

- :func:`drop_second_sightings`: an aircraft detection left to start a track, and a tentative
  aircraft track, inside the footprint (:mod:`patriot.tracking.footprint`) of an aircraft track
  measured this step are a second detection of that aircraft: no track is born, and its type
  evidence goes to the aircraft's track.
- :class:`OverlapHistory`: two established aircraft tracks whose footprints share at least
  ``merge_overlap`` of the smaller one for ``merge_after_steps`` steps in a row are merged into
  the older (:meth:`patriot.tracking.track_entry.TrackEntry.absorb`; its id stays).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from patriot.assets import aircraft_classes
from patriot.tracking.footprint import footprint_overlap
from patriot.tracking.track_entry import TrackEntry


def drop_second_sightings(
    entries: list[TrackEntry], born: list[TrackEntry], t: float
) -> tuple[list[TrackEntry], list[TrackEntry]]:
    """Drop the newborn ``born`` and tentative aircraft tracks that lie inside the footprint of an
    aircraft measured at ``t`` [s] (a confirmed track of ``entries``, or a newborn taken before
    them: the more confident first), handing their evidence to it. Returns the tracks of
    ``entries`` kept and the newborns kept."""
    aircraft = set(aircraft_classes())
    covering = [e for e in entries if e.state == "confirmed" and e.last_seen_t == t]
    footprints = [(e, f) for e in covering if (f := e.footprint()) is not None]
    dropped: set[int] = set()
    newborn = {e.serial for e in born}
    tentative = [e for e in entries if e.state == "tentative"]
    for entry in sorted(tentative, key=lambda e: -e.confidence) + sorted(born, key=lambda e: -e.confidence):
        x, y = entry.filter.mean[:2]
        host = next((e for e, f in footprints if f.contains(x, y)), None)
        if entry.class_name in aircraft and host is not None:
            evidence, wings = (
                entry.observed if entry.serial in newborn else (entry.evidence, entry.wings_seen)
            )
            host.evidence += evidence
            host.wings_seen += wings
            dropped.add(entry.serial)
        elif entry.serial in newborn and (footprint := entry.footprint()) is not None:
            footprints.append((entry, footprint))
    return [e for e in entries if e.serial not in dropped], [e for e in born if e.serial not in dropped]


@dataclass
class OverlapHistory:
    """How many steps in a row each pair of established aircraft tracks has overlapped.

    ``steps``: (older serial, younger serial) → steps in a row their footprints overlapped."""

    steps: dict[tuple[int, int], int] = field(default_factory=dict)

    def merge_overlapping(
        self, entries: list[TrackEntry], merge_overlap: float, merge_after_steps: int
    ) -> list[TrackEntry]:
        """Count this step's overlaps (a share of at least ``merge_overlap`` of the smaller
        footprint) and merge each pair that has overlapped ``merge_after_steps`` steps in a row
        into its older track; return the tracks left."""
        established = [(e, f) for e in entries if e.state != "tentative" and (f := e.footprint())]
        established.sort(key=lambda item: item[0].serial)
        counts: dict[tuple[int, int], int] = {}
        for i, (older, a) in enumerate(established):
            for younger, b in established[i + 1 :]:
                reach = math.hypot(a.length, a.width) / 2 + math.hypot(b.length, b.width) / 2
                if math.hypot(a.x - b.x, a.y - b.y) < reach and footprint_overlap(a, b) >= merge_overlap:
                    pair = (older.serial, younger.serial)
                    counts[pair] = self.steps.get(pair, 0) + 1
        self.steps = counts
        gone: set[int] = set()
        by_serial = {e.serial: e for e in entries}
        for (older, younger), steps in sorted(counts.items()):
            if steps >= merge_after_steps and not {older, younger} & gone:
                by_serial[older].absorb(by_serial[younger])
                gone.add(younger)
        if not gone:
            return entries
        self.steps = {pair: n for pair, n in counts.items() if not set(pair) & gone}
        return [e for e in entries if e.serial not in gone]
