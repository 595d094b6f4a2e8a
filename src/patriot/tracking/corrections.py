"""Operator corrections from the board, as the tracker takes them: the :class:`Correction` record
and the :class:`CorrectionMemory` that makes a correction outlast the next frames.

An operator on the Ouija board places an asset the cameras miss, moves one the pipeline put in
the wrong place (or pointing the wrong way), removes a false one, merges two tracks of one aircraft
and undoes any of these. :meth:`patriot.tracking.tracker.DeckTracker.apply_correction` applies each
to the tracks at once; the memory then screens every later time step's detections
(:meth:`CorrectionMemory.screen`) so that the pipeline's next frames do not undo the operator's word:

- **place**: a confirmed track is born at the operator's pose (named by the board's id) and *held*
  there: while no detection of its kind agrees with the pose (within ``agree_m`` and
  ``agree_deg``), the operator's pose is added to the step as a measurement (confidence 1,
  σ ``position_sigma_m`` / ``yaw_sigma_deg``). The hold ends when the cameras see the asset there.
- **move**: the track restarts at the corrected pose (a new filter: position and heading to the
  operator's σ, no velocity) and is held there, as a placed one is, for at most ``hold_s``; for as
  long, detections inside its pre-correction footprint that disagree with the correction are
  dropped (they are what the operator corrected) and cannot start a track. Once a detection agrees
  with the correction (within the tolerances and nearer to the corrected pose than to the one it
  replaced), the cameras have the asset where the operator put it: hold and exclusion end, and
  the track follows its detections again.
- **remove**: the track is deleted; for ``exclusion_s`` every detection inside its footprint is
  dropped, so no track is born there (a real asset passing through coasts over it meanwhile).
- **merge**: the younger track is merged into the older (``asset_id``), which keeps its id and pose;
  for ``exclusion_s`` the detections inside the younger's footprint are demoted to low confidence,
  so they can still update an established track (the merged one) but never start one.
- **undo** lifts what the named correction imposed: a placed track is deleted, a move's hold and
  exclusion end (the cameras rule again), a removed or merged-away track is restored as it was.

A footprint is the class's rectangle (length × span, aircraft from their model file) at the pose,
grown by ``footprint_margin_m``; a disc when the heading is unknown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any, Literal, get_args

import numpy as np

from patriot.assets import aircraft_classes, asset_kind, load_aircraft
from patriot.errors import PatriotError
from patriot.records import DeckPose, wrap_deg

CorrectionAction = Literal["place", "move", "remove", "merge", "undo"]
CORRECTION_ACTIONS: tuple[CorrectionAction, ...] = get_args(CorrectionAction)
#: Footprint (length, width) in metres of a class without a model file (people, equipment).
OTHER_FOOTPRINT_M = (4.0, 3.0)


@dataclass(frozen=True)
class Correction:
    """One operator correction from the board.

    ``seq``: the board's event number (corrections come in ``seq`` order; an undo names one by it).
    ``asset_id``: the asset placed, moved or removed; for a merge, the id kept (the older track).
    ``x``, ``y`` [m] and ``yaw_deg`` [deg, SPEC 1 yaw: counter-clockwise from the bow; None: no
    heading]: the operator's pose of a place or move. ``class_name`` and ``side_number``: a placed
    asset's type and side number. ``merged_id``: a merge's younger track, merged into
    ``asset_id``. ``undoes``: an undo's target ``seq``.
    """

    seq: int
    action: CorrectionAction
    asset_id: str | None = None
    x: float | None = None
    y: float | None = None
    yaw_deg: float | None = None
    class_name: str | None = None
    side_number: str | None = None
    merged_id: str | None = None
    undoes: int | None = None

    def __post_init__(self) -> None:
        if self.action not in CORRECTION_ACTIONS:
            raise PatriotError(f"correction {self.seq}: unknown action {self.action!r}")
        needed = {
            "place": ("asset_id", "x", "y", "class_name"),
            "move": ("asset_id", "x", "y"),
            "remove": ("asset_id",),
            "merge": ("asset_id", "merged_id"),
            "undo": ("undoes",),
        }[self.action]
        for name in needed:
            if getattr(self, name) is None:
                raise PatriotError(f"correction {self.seq} ({self.action}): {name} is missing")
        for name in ("x", "y", "yaw_deg"):
            value = getattr(self, name)
            if value is not None and not math.isfinite(value):
                raise PatriotError(f"correction {self.seq}: {name} is not a finite number")

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> Correction:
        """From one correction of the board's ``GET /api/runs/{run}/corrections`` (docs/board.md):
        ``seq``, ``action``, ``id``, ``merged_id``, ``undoes`` and the pose in ``after``."""
        after = data.get("after") or {}
        pose_of = data["action"] in ("place", "move")
        try:
            return cls(
                seq=int(data["seq"]),
                action=data["action"],
                asset_id=data.get("id"),
                x=after.get("x") if pose_of else None,
                y=after.get("y") if pose_of else None,
                yaw_deg=after.get("yaw_deg") if pose_of else None,
                class_name=after.get("class") if data["action"] == "place" else None,
                side_number=after.get("side_number") or None,
                merged_id=data.get("merged_id"),
                undoes=data.get("undoes"),
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise PatriotError(f"board correction {data.get('seq')!r}: malformed ({exc})") from None


@dataclass
class CorrectionConfig:
    """How long and how strongly a correction holds; metres, degrees, seconds of board time."""

    hold_s: float = 10.0
    exclusion_s: float = 10.0
    agree_m: float = 3.0
    agree_deg: float = 20.0
    position_sigma_m: float = 0.05
    yaw_sigma_deg: float = 0.2
    footprint_margin_m: float = 1.0


@dataclass
class _Hold:
    """A track held at the operator's pose until the cameras agree with it, or ``until_t`` [s];
    ``before``: a moved track's pose before the correction."""

    seq: int
    pose: DeckPose
    until_t: float
    before: DeckPose | None = None


@dataclass
class _Exclusion:
    """Detections inside ``footprint`` are dropped (or demoted) until ``until_t``, except those
    that agree with ``spare`` (a moved track's hold)."""

    seq: int
    footprint: DeckPose
    until_t: float
    demote: bool = False
    spare: _Hold | None = None


@dataclass
class CorrectionMemory:
    """What the corrections applied so far still impose on later time steps (module doc).

    ``graveyard`` keeps, per correction ``seq``, the tracker's own record of a track a remove or
    merge deleted, so an undo can restore it; the memory does not look inside it.
    """

    config: CorrectionConfig = field(default_factory=CorrectionConfig)
    holds: dict[str, _Hold] = field(default_factory=dict)
    exclusions: list[_Exclusion] = field(default_factory=list)
    graveyard: dict[int, object] = field(default_factory=dict)
    placed: dict[int, str] = field(default_factory=dict)

    def operator_pose(self, correction: Correction, class_name: str) -> DeckPose:
        """The correction's pose as a measurement: confidence 1, the operator's small covariance."""
        cfg = self.config
        yaw_var = math.radians(cfg.yaw_sigma_deg) ** 2 if correction.yaw_deg is not None else math.inf
        covariance = np.diag([cfg.position_sigma_m**2, cfg.position_sigma_m**2, yaw_var])
        yaw = None if correction.yaw_deg is None else wrap_deg(float(correction.yaw_deg))
        return DeckPose(
            f"correction:{correction.seq}", class_name, float(correction.x), float(correction.y), yaw, 1.0,
            covariance,
        )  # fmt: skip

    # -- what the tracker tells it ------------------------------------------------------------

    def placed_track(self, correction: Correction, pose: DeckPose) -> None:
        """A track was born of a place: held until the cameras see it there."""
        self.holds[correction.asset_id] = _Hold(correction.seq, pose, math.inf)
        self.placed[correction.seq] = correction.asset_id

    def moved_track(self, correction: Correction, before: DeckPose, pose: DeckPose, t: float) -> None:
        """A track was moved from ``before`` to ``pose`` at time ``t`` [s]."""
        hold = _Hold(correction.seq, pose, t + self.config.hold_s, before)
        self.holds[correction.asset_id] = hold
        self.exclusions.append(_Exclusion(correction.seq, before, hold.until_t, spare=hold))

    def deleted_track(self, correction: Correction, pose: DeckPose, entry: object, t: float) -> None:
        """A remove (drop detections) or merge (demote them) deleted the track at ``pose``."""
        self.holds.pop(pose.id, None)
        self.graveyard[correction.seq] = entry
        until = t + self.config.exclusion_s
        self.exclusions.append(_Exclusion(correction.seq, pose, until, demote=correction.action == "merge"))

    def undo(self, seq: int) -> tuple[bool, str | None, object | None]:
        """Lift correction ``seq``: returns whether anything was left of it, the id of a placed
        track to delete and the tracker's record of a deleted track to restore (None: none)."""
        left = len(self.exclusions) + len(self.holds)
        self.exclusions = [e for e in self.exclusions if e.seq != seq]
        self.holds = {k: h for k, h in self.holds.items() if h.seq != seq}
        placed, restored = self.placed.pop(seq, None), self.graveyard.pop(seq, None)
        lifted = left != len(self.exclusions) + len(self.holds) or placed is not None or restored is not None
        return lifted, placed, restored

    # -- each time step -------------------------------------------------------------------------

    def screen(
        self, t: float, detections: list[DeckPose], low_confidence: float, high_confidence: float
    ) -> list[DeckPose]:
        """This step's detections at time ``t`` [s] as the corrections leave them (module doc):
        those in an excluded footprint dropped or demoted to ``low_confidence`` (below
        ``high_confidence``, so they start no track), and each held track's operator pose added
        while no detection agrees with it."""
        self.exclusions = [e for e in self.exclusions if e.until_t >= t]
        self.holds = {k: h for k, h in self.holds.items() if h.until_t >= t}
        demotable = low_confidence < high_confidence
        out = []
        for detection in detections:
            zone = next((e for e in self.exclusions if self._inside(detection, e.footprint)), None)
            if zone is not None and not (zone.spare is not None and self._agrees(detection, zone.spare)):
                if not (zone.demote and demotable):
                    continue
                detection = replace(detection, confidence=min(detection.confidence, low_confidence))
            out.append(detection)
        for track_id, hold in list(self.holds.items()):
            if any(self._agrees(d, hold) for d in out):  # the cameras see it there now
                del self.holds[track_id]
                self.exclusions = [e for e in self.exclusions if e.seq != hold.seq]
                continue
            out.append(hold.pose.bare())
        return out

    def _agrees(self, detection: DeckPose, hold: _Hold) -> bool:
        """Whether ``detection`` sees the held asset where the operator put it: of its kind,
        within ``agree_m`` and ``agree_deg`` of the pose, and (a move) nearer to it than to the
        pose the operator corrected, in units of those tolerances."""
        if asset_kind(detection.class_name) != asset_kind(hold.pose.class_name):
            return False
        distance, turn = self._offsets(detection, hold.pose)
        if distance > self.config.agree_m or turn > self.config.agree_deg:
            return False
        if hold.before is None:
            return True
        old_distance, old_turn = self._offsets(detection, hold.before)
        cfg = self.config
        return (
            distance / cfg.agree_m + turn / cfg.agree_deg
            < old_distance / cfg.agree_m + old_turn / cfg.agree_deg
        )

    @staticmethod
    def _offsets(detection: DeckPose, pose: DeckPose) -> tuple[float, float]:
        """Distance [m] and heading difference [deg, 0 when either heading is unknown]."""
        distance = math.hypot(detection.x - pose.x, detection.y - pose.y)
        if detection.yaw_deg is None or pose.yaw_deg is None:
            return distance, 0.0
        return distance, abs(wrap_deg(detection.yaw_deg - pose.yaw_deg))

    def _inside(self, detection: DeckPose, footprint: DeckPose) -> bool:
        """Whether the detection's reference point lies in ``footprint``'s rectangle (module doc)."""
        length, width = footprint_size(footprint.class_name)
        margin = self.config.footprint_margin_m
        dx, dy = detection.x - footprint.x, detection.y - footprint.y
        if footprint.yaw_deg is None:
            return math.hypot(dx, dy) <= max(length, width) / 2 + margin
        yaw = math.radians(footprint.yaw_deg)
        along = dx * math.cos(yaw) + dy * math.sin(yaw)
        across = -dx * math.sin(yaw) + dy * math.cos(yaw)
        return abs(along) <= length / 2 + margin and abs(across) <= width / 2 + margin


@lru_cache(maxsize=64)
def footprint_size(class_name: str) -> tuple[float, float]:
    """(length, width) in metres of an asset class: an aircraft's from its model (wings spread)."""
    if class_name in aircraft_classes():
        model = load_aircraft(class_name)
        return model.length, model.span
    return OTHER_FOOTPRINT_M
