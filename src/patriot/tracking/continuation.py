"""A lost track found again: a track confirmed this step that a moving track, coasting since it
lost its aircraft, could have become continues that track.

At a slow step rate (a live loop on a loaded machine: one step every second or more) an aircraft
that changes its motion between two steps can land beyond its track's gates: the track coasts on
its old motion while the aircraft's detections start a tentative track, which the next sightings
confirm. Without this rule the deck then shows two aircraft for one (the coasting ghost, until
its coast ends, and the new track under a new id). With it, the new track's filter goes on under
the lost track's id, with both type beliefs (:meth:`patriot.tracking.track_entry.TrackEntry.absorb`).

The tracker applies it to aircraft and vehicles (``TrackerConfig.continue_lost``), not to the
classes it tracks by position alone (people). A coasting track may continue into a newly
confirmed one when

- both are of one kind (every aircraft type is one kind: :func:`patriot.assets.asset_kind`);
- the coasting track is older, was moving (a parked aircraft hidden behind another stays where
  it is: it is not the one that drove off), and is not measured this step;
- the new track's position is within what the asset can cover since the coasting track's last
  measurement: ``gate_m + speed_mps × (t − last_seen_t)`` of its last measured position
  (``speed_mps``: the fastest an asset moves on the deck, ``TrackerConfig.tentative_speed_mps``).

Of several coasting candidates the one whose prediction lies nearest the new track continues it;
each coasting track continues at most one.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from patriot.tracking.track_entry import TrackEntry


def reachable(
    lost: TrackEntry, found_xy: tuple[float, float], t: float, gate_m: float, speed_mps: float
) -> bool:
    """Whether ``lost``'s asset can be at ``found_xy`` (m) at ``t`` [s]: within ``gate_m`` plus
    ``speed_mps`` × the time since its last measurement of where it was then."""
    if lost.last_seen_xy is None:
        return False
    elapsed = max(t - lost.last_seen_t, 0.0)
    distance = math.hypot(found_xy[0] - lost.last_seen_xy[0], found_xy[1] - lost.last_seen_xy[1])
    return distance <= gate_m + speed_mps * elapsed


def continue_lost_tracks(
    entries: list[TrackEntry],
    confirmed_now: set[int],
    t: float,
    gate_m: float,
    speed_mps: float,
    kind: Callable[[str], str],
) -> list[TrackEntry]:
    """``entries`` after each track of ``confirmed_now`` (serials of tracks confirmed at ``t``)
    that a lost track could have become is absorbed by that track (module doc); the absorbed are
    left out of the list returned."""
    lost = [e for e in entries if e.state == "coasting" and e.last_seen_t < t and not e.filter.stationary]
    if not lost or not confirmed_now:
        return entries
    gone: set[int] = set()
    taken: set[int] = set()
    for found in sorted((e for e in entries if e.serial in confirmed_now), key=lambda e: e.serial):
        mean = found.filter.mean
        xy = (float(mean[0]), float(mean[1]))
        candidates = [
            e
            for e in lost
            if e.serial < found.serial
            and e.serial not in taken
            and kind(e.class_name) == kind(found.class_name)
            and reachable(e, xy, t, gate_m, speed_mps)
        ]
        if not candidates:
            continue
        nearest = min(
            candidates,
            key=lambda e: math.hypot(float(e.filter.mean[0]) - xy[0], float(e.filter.mean[1]) - xy[1]),
        )
        nearest.absorb(found)
        taken.add(nearest.serial)
        gone.add(found.serial)
    return [e for e in entries if e.serial not in gone]
