"""Operator corrections on the board: what each one adds to the feed's picture, and the checks
that turn an operator's request into a correction event.

A correction is an event of kind ``"correction"`` in its run's log (:mod:`patriot.board.store`),
payload ``{"action", "who", "id", "merged_id", "undoes", "before", "after"}``; the log is the
audit trail (who, when, what was shown before, what after). Replaying a run's events rebuilds the
:class:`CorrectionLayer` with the rest of its picture:

- **place**: the asset shows at once at the operator's pose, as an *overlay*, until the feed
  answers it (below) — and for as long as the feed does not, since no camera may see it;
- **move**: the asset shows at the corrected pose until the feed answers the correction;
- **remove**: the id is hidden, whatever the feed says of it, until the removal is undone;
- **merge**: the younger id is hidden (the two show as the older one, which takes the younger's
  side number and squadron where it has none);
- **undo**: the correction named is lifted: a placed asset is hidden, a moved one shows at the
  pose it had before (until the feed answers the undo), a removed or merged-away one shows again
  (at its last pose, until the feed answers, if the feed no longer lists it).

A poses record *answers* a correction when its ``corrections_seq`` (the newest correction the
feed's tracker had taken when it made the record) is at least the correction's seq: the tracker
knows of it, so the record's poses stand. A feed that sends no ``corrections_seq`` answers a move
or restore with its next fused record (or a per-camera record listing the asset), and a place
only with a record listing its id.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from patriot.assets import Deck, aircraft_classes

#: Fields of the asset entries kept in ``before`` / ``after`` (the audit's view of an asset).
AUDIT_FIELDS = ("id", "class", "x", "y", "yaw_deg", "confidence", "state", "wings", "side_number", "squadron")
POSE_FIELDS = ("x", "y", "yaw_deg")


class CorrectionRefused(ValueError):
    """A correction the board cannot take, with its HTTP ``status`` (404, 409, 422) and a
    one-line reason."""

    def __init__(self, status: int, message: str) -> None:
        super().__init__(message)
        self.status = status


@dataclass
class Overlay:
    """An asset shown where a correction put it: the correction's ``seq``, its ``kind``
    (``placed``, ``moved``, ``restored``) and the asset (the fields of
    :class:`patriot.board.state.LiveAsset`)."""

    seq: int
    kind: str
    asset: dict[str, Any]


@dataclass
class CorrectionLayer:
    """What a run's corrections add to its feed's picture (module doc): ``overlays`` (id →
    :class:`Overlay`), ``hidden`` (id → seq of the correction hiding it), ``active`` (seq →
    payload of each correction not undone), ``undone`` (seq → seq of the undo) and ``last_seq``
    (the newest correction's seq, 0 before any)."""

    overlays: dict[str, Overlay] = field(default_factory=dict)
    hidden: dict[str, int] = field(default_factory=dict)
    active: dict[int, dict[str, Any]] = field(default_factory=dict)
    undone: dict[int, int] = field(default_factory=dict)
    last_seq: int = 0

    def to_json(self) -> dict[str, Any]:
        return {
            "last_seq": self.last_seq,
            "overlays": {k: asdict(v) for k, v in self.overlays.items()},
            "hidden": self.hidden,
            "active": {str(k): v for k, v in self.active.items()},
            "undone": {str(k): v for k, v in self.undone.items()},
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> CorrectionLayer:
        return cls(
            overlays={k: Overlay(**v) for k, v in data["overlays"].items()},
            hidden=dict(data["hidden"]),
            active={int(k): v for k, v in data["active"].items()},
            undone={int(k): int(v) for k, v in data["undone"].items()},
            last_seq=int(data["last_seq"]),
        )

    # -- replaying the log ------------------------------------------------------------------------

    def apply(
        self,
        seq: int,
        t: float,
        payload: dict[str, Any],
        shown: Callable[[str], dict[str, Any] | None],
        on_feed: Callable[[str], bool],
        labels: dict[str, dict[str, str]],
    ) -> None:
        """Apply correction event ``seq`` made at board time ``t`` [s]. ``shown(id)``: the asset
        as the picture shows it now (LiveAsset fields) or None; ``on_feed(id)``: whether the feed's
        last records list it; ``labels``: the run's labels, which a place and a merge set."""
        action, asset_id = payload["action"], payload.get("id")
        self.last_seq = seq
        if action == "undo":
            self._undo(seq, t, payload["undoes"], shown, on_feed, labels)
            return
        self.active[seq] = payload
        after = payload.get("after") or {}
        if action == "place":
            self.hidden.pop(asset_id, None)
            self.overlays[asset_id] = Overlay(seq, "placed", _live_asset(after, t))
            if after.get("side_number"):
                labels.setdefault(asset_id, {"side_number": "", "squadron": ""})["side_number"] = after[
                    "side_number"
                ]
        elif action == "move":
            base = shown(asset_id)
            if base is not None:
                self.overlays[asset_id] = Overlay(seq, "moved", {**base, **_pose(after), "updated_t": t})
        elif action == "remove":
            self.hidden[asset_id] = seq
            self.overlays.pop(asset_id, None)
        elif action == "merge":
            merged = payload["merged_id"]
            self.hidden[merged] = seq
            self.overlays.pop(merged, None)
            labels[asset_id] = {
                "side_number": after.get("side_number", ""),
                "squadron": after.get("squadron", ""),
            }

    def _undo(
        self,
        seq: int,
        t: float,
        target_seq: int,
        shown: Callable[[str], dict[str, Any] | None],
        on_feed: Callable[[str], bool],
        labels: dict[str, dict[str, str]],
    ) -> None:
        target = self.active.pop(target_seq, None)
        if target is None:
            return
        self.undone[target_seq] = seq
        action, asset_id, before = target["action"], target["id"], target.get("before") or {}
        if action == "place":
            overlay = self.overlays.get(asset_id)
            if overlay is not None and overlay.seq == target_seq:
                del self.overlays[asset_id]
            self.hidden[asset_id] = seq
        elif action == "move":
            base = shown(asset_id)
            if base is not None:
                self.overlays[asset_id] = Overlay(seq, "moved", {**base, **_pose(before), "updated_t": t})
        elif action in ("remove", "merge"):
            back_id = asset_id if action == "remove" else target["merged_id"]
            back = before if action == "remove" else before["merged"]
            if self.hidden.get(back_id) == target_seq:
                del self.hidden[back_id]
                if not on_feed(back_id):
                    self.overlays[back_id] = Overlay(seq, "restored", _live_asset(back, t))
            if action == "merge":
                kept = before["kept"]
                labels[asset_id] = {
                    "side_number": kept.get("side_number", ""),
                    "squadron": kept.get("squadron", ""),
                }

    def answer(self, record: dict[str, Any]) -> None:
        """Retire the overlays a poses record answers (module doc)."""
        taken = record.get("corrections_seq")
        listed = {asset["id"] for asset in record["assets"]}
        fused = record.get("camera") is None
        for asset_id, overlay in list(self.overlays.items()):
            if taken is not None:
                answered = taken >= overlay.seq
            elif overlay.kind == "placed":
                answered = asset_id in listed
            else:
                answered = fused or asset_id in listed
            if answered:
                del self.overlays[asset_id]

    def newest_active(self) -> int | None:
        """The seq of the newest correction not undone, or None."""
        return max(self.active, default=None)


def _pose(entry: dict[str, Any]) -> dict[str, Any]:
    return {key: entry[key] for key in POSE_FIELDS if key in entry}


def _live_asset(entry: dict[str, Any], t: float) -> dict[str, Any]:
    """LiveAsset fields of an asset from an audit entry, seen at board time ``t`` [s]."""
    return {
        "id": entry["id"],
        "class_name": entry["class"],
        "x": float(entry["x"]),
        "y": float(entry["y"]),
        "yaw_deg": entry.get("yaw_deg"),
        "confidence": float(entry.get("confidence", 1.0)),
        "state": entry.get("state") or "confirmed",
        "predicted": False,
        "last_seen_t": t,
        "updated_t": t,
        "wings": entry.get("wings"),
    }


def audit_entry(asset: dict[str, Any]) -> dict[str, Any]:
    """An asset of the picture (``GET /api/state`` fields) as kept in ``before`` / ``after``."""
    return {key: asset.get(key) for key in AUDIT_FIELDS}


def check_pose_on_deck(deck: Deck, x: float, y: float) -> None:
    """422 unless (x, y) [m] is on the flight deck (inside its outline, off the island) or on an
    elevator."""
    on_deck = bool(deck.stands_on([[x, y]])[0])
    on_elevator = any(name.startswith("elevator") for name in deck.zones_at(x, y))
    if not (on_deck or on_elevator):
        raise CorrectionRefused(422, f"pose x={x:g} m, y={y:g} m is not on the flight deck")


def known_class(name: str, person_classes: set[str], equipment: set[str]) -> None:
    """422 unless ``name`` is an aircraft type with a model file, a person or known equipment."""
    known = set(aircraft_classes()) | person_classes | equipment
    if name not in known:
        raise CorrectionRefused(422, f"unknown asset type {name!r} (known: {', '.join(sorted(known))})")
