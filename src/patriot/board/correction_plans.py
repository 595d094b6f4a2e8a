"""An operator's correction request checked against the current picture and turned into the
payload of its ``correction`` event (:mod:`patriot.board.corrections` says what each adds to the
picture once logged), and a logged correction as ``GET /api/runs/{run}/corrections`` lists it.

Each plan reads the run's :class:`~patriot.board.state.BoardState` and returns the payload fields
it sets (``id``, ``merged_id``, ``undoes``, ``before``, ``after``); a request the board cannot take
is a :class:`~patriot.board.corrections.CorrectionRefused` (404, 409 or 422) or, for an id the run
has never seen, an :class:`UnknownAsset`.
"""

from __future__ import annotations

from typing import Any

from patriot.assets import Deck
from patriot.board.corrections import CorrectionRefused, audit_entry, check_pose_on_deck, known_class
from patriot.board.log_records import Event
from patriot.board.schemas import CorrectionIn, MergeIn, MoveIn, PlaceIn, UndoIn
from patriot.board.state import EQUIPMENT_SIZES, PERSON_CLASSES, BoardState


class UnknownAsset(KeyError):
    """An operator action names an id the current run has never seen."""


def plan_correction(
    action: str, body: CorrectionIn, state: BoardState, deck: Deck, run_id: str
) -> dict[str, Any]:
    """The payload fields of correction ``action`` (``place``, ``move``, ``remove``, ``merge``,
    ``undo``) asked by ``body`` on run ``run_id``'s picture ``state``."""
    if action == "place":
        return plan_place(body, state, deck)
    if action == "move":
        return plan_move(body, state, deck)
    if action == "remove":
        return {"id": body.id, "before": shown_asset(state, body.id)}
    if action == "merge":
        return plan_merge(body, state)
    if action == "undo":
        return plan_undo(body, state, run_id)
    raise ValueError(f"unknown correction {action!r}")


def shown_asset(state: BoardState, asset_id: str) -> dict[str, Any]:
    """The asset as the picture shows it, as the audit keeps it; 404 for an id never on the board
    in this run, 409 for one not shown now."""
    if asset_id not in state.known_ids:
        raise UnknownAsset(asset_id)
    asset = state.shown_asset(asset_id)
    if asset is None:
        hiding = state.corrections.hidden.get(asset_id)
        why = "is not on the deck now"
        if hiding is not None:
            why = f"is hidden by correction {hiding} (undo it to show the asset again)"
        raise CorrectionRefused(409, f"asset {asset_id!r} {why}")
    label = state.labels.get(asset_id, {})
    labels = {key: label.get(key, "") for key in ("side_number", "squadron")}
    return audit_entry({**asset, "class": asset["class_name"], **labels})


def plan_place(body: PlaceIn, state: BoardState, deck: Deck) -> dict[str, Any]:
    """A new asset at the operator's pose, under ``body.id`` or the first free ``OP<n>``."""
    known_class(body.class_name, PERSON_CLASSES, set(EQUIPMENT_SIZES))
    check_pose_on_deck(deck, body.x, body.y)
    known = state.known_ids
    asset_id = body.id or next(f"OP{n}" for n in range(1, len(known) + 2) if f"OP{n}" not in known)
    if asset_id in known:
        raise CorrectionRefused(409, f"asset {asset_id!r} has already been on the board in this run")
    after = {"id": asset_id, "class": body.class_name, "x": body.x, "y": body.y}
    after |= {"yaw_deg": body.yaw_deg, "side_number": body.side_number}
    return {"id": asset_id, "after": after}


def plan_move(body: MoveIn, state: BoardState, deck: Deck) -> dict[str, Any]:
    """A shown asset moved to the operator's pose (its heading kept when none is given)."""
    asset = shown_asset(state, body.id)
    check_pose_on_deck(deck, body.x, body.y)
    yaw = body.yaw_deg if body.yaw_deg is not None else asset["yaw_deg"]
    before = {key: asset[key] for key in ("x", "y", "yaw_deg")}
    return {"id": body.id, "before": before, "after": {"x": body.x, "y": body.y, "yaw_deg": yaw}}


def plan_merge(body: MergeIn, state: BoardState) -> dict[str, Any]:
    """Two shown ids of one asset: the one first seen is kept and takes the other's labels where
    it has none."""
    first, second = (shown_asset(state, asset_id) for asset_id in body.ids)
    seen = state.first_seen
    kept, merged = sorted((first, second), key=lambda a: (seen.get(a["id"], 0.0), a["id"]))
    label = {key: kept[key] or merged[key] for key in ("side_number", "squadron")}
    return {
        "id": kept["id"],
        "merged_id": merged["id"],
        "before": {"kept": kept, "merged": merged},
        "after": {"id": kept["id"], **label},
    }


def plan_undo(body: UndoIn, state: BoardState, run_id: str) -> dict[str, Any]:
    """The active correction ``body.seq`` (default: the newest) lifted: its before and after
    swapped."""
    layer = state.corrections
    target = body.seq if body.seq is not None else layer.newest_active()
    if target is None:
        raise CorrectionRefused(409, f"nothing to undo in run {run_id}")
    if target in layer.undone:
        raise CorrectionRefused(409, f"correction {target} was already undone (by {layer.undone[target]})")
    if target not in layer.active:
        raise CorrectionRefused(404, f"no correction {target} in run {run_id}")
    done = layer.active[target]
    return {
        "id": done["id"],
        "merged_id": done.get("merged_id"),
        "undoes": target,
        "before": done.get("after"),
        "after": done.get("before"),
    }


def correction_json(event: Event, run_id: str, undone_by: int | None = None) -> dict[str, Any]:
    """A correction event as ``GET /api/runs/{run}/corrections`` lists it (``CorrectionOut``)."""
    payload = event.payload
    return {
        "seq": event.seq,
        "run": run_id,
        "t": event.t,
        "wall": event.wall,
        "action": payload["action"],
        "who": payload["who"],
        "id": payload.get("id"),
        "merged_id": payload.get("merged_id"),
        "undoes": payload.get("undoes"),
        "before": payload.get("before"),
        "after": payload.get("after"),
        "undone_by": undone_by,
    }
