"""Danger alerts: which people stand inside which active danger area, started and ended once each.

Active areas, from the run's picture (:class:`patriot.board.state.BoardState`) and the data file
(:mod:`patriot.board.danger_rules`):

- an aircraft's intake, exhaust, rotor and propeller areas, placed at its pose, while it taxis (its
  reference point moved faster than ``taxi_speed_mps`` within the last ``taxi_hold_s``) or while
  its ``engine_turning`` marker is set; a rotor only with its blades spread; none for an aircraft
  without a heading;
- a moving vehicle's path: a corridor from its reference point along its direction of motion;
- the deck's landing area, while an operator has set it to be clear.

An alert is one (area, person) pair, keyed ``AREA/PERSON`` with the area's id ``SOURCE/KIND``
(``deck/landing_area`` for the landing area). :func:`alert_transitions` gives the ``alert`` events
the board logs after each change of the picture: ``start`` when a person's reference point is in
an active area (edge included) with no open alert; ``end`` once the person is more than
``exit_margin_m`` outside it, the area is no longer active or the person has left the picture.
Point-in-polygon and the distances are OpenCV's (:func:`danger_rules.signed_distance`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import cv2
import numpy as np

from patriot.assets import Deck
from patriot.board.danger_rules import DangerRules, load_rules, rectangle, to_deck
from patriot.board.log_records import Event
from patriot.board.state import PERSON_CLASSES, BoardState, LiveAsset, class_info

LANDING_AREA_ID = "deck/landing_area"
#: The fields of an alert's payload that name it and its area (an alert's person comes after them).
AREA_FIELDS = ("key", "kind", "area", "source", "source_class")


@dataclass(frozen=True)
class ActiveArea:
    """A danger area active now: ``id`` (``SOURCE/KIND``), ``kind`` (intake, exhaust, rotor,
    propeller, vehicle_path, landing_area), the asset it belongs to (None for the landing area) and
    its polygons, each (n, 2) in the deck frame [m]."""

    id: str
    kind: str
    source: str | None
    source_class: str | None
    polygons: tuple[np.ndarray, ...]

    @cached_property
    def _contours(self) -> tuple[np.ndarray, ...]:
        return tuple(np.asarray(p, dtype=np.float32).reshape(-1, 1, 2) for p in self.polygons)

    @cached_property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The area's bounding box: (2,) lowest and (2,) highest deck x, y [m]."""
        points = np.vstack(self.polygons)
        return points.min(axis=0), points.max(axis=0)

    def depth(self, x: float, y: float) -> float:
        """How far [m] the deck point (x, y) is inside the area (negative: outside); OpenCV's
        signed distance to each polygon's edge (as :func:`danger_rules.signed_distance`)."""
        point = (float(x), float(y))
        return max(cv2.pointPolygonTest(contour, point, True) for contour in self._contours)

    def may_hold(self, points: np.ndarray) -> np.ndarray:
        """(m, 2) deck points → (m,) bool: inside the bounding box (edge included), where
        :meth:`depth` can be ≥ 0; a cheap first cut."""
        low, high = self.bounds
        return np.all((points >= low) & (points <= high), axis=1)


def _engines_running(state: BoardState, asset: LiveAsset, rules: DangerRules, t: float) -> bool:
    if state.markers.get(asset.id, {}).get("engine_turning"):
        return True
    motion = state.danger.motion.get(asset.id)
    return motion is not None and motion.moved_t is not None and t - motion.moved_t <= rules.taxi_hold_s


def _aircraft_areas(asset: LiveAsset, rules: DangerRules) -> list[ActiveArea]:
    if asset.yaw_deg is None:
        return []
    areas = []
    for spec in rules.aircraft[asset.class_name]:
        if spec.blades_spread_only and asset.wings == "folded":
            continue
        polygons = tuple(to_deck(p, asset.x, asset.y, asset.yaw_deg) for p in spec.polygons)
        areas.append(ActiveArea(f"{asset.id}/{spec.kind}", spec.kind, asset.id, asset.class_name, polygons))
    return areas


def _vehicle_path(state: BoardState, asset: LiveAsset, rules: DangerRules) -> ActiveArea | None:
    motion = state.danger.motion.get(asset.id)
    if motion is None or motion.direction is None or motion.speed <= rules.vehicle_speed_mps:
        return None
    info = class_info(asset.class_name)
    length = info.length / 2.0 + max(motion.speed * rules.lookahead_s, rules.min_length_m)
    width = info.span + 2.0 * rules.margin_m
    direction = np.asarray(motion.direction)
    centre = np.array([asset.x, asset.y]) + direction * length / 2.0
    heading = float(np.degrees(np.arctan2(direction[1], direction[0])))
    polygon = rectangle(centre, length, width, heading)
    return ActiveArea(f"{asset.id}/vehicle_path", "vehicle_path", asset.id, asset.class_name, (polygon,))


def active_areas(state: BoardState, deck: Deck, rules: DangerRules | None = None) -> list[ActiveArea]:
    """Every danger area active in the picture (shown assets, at their shown poses), by id."""
    rules = rules or load_rules()
    t = state.t if state.t is not None else 0.0
    areas: list[ActiveArea] = []
    for asset, _ in state.shown_assets():
        if asset.class_name in rules.aircraft:
            if _engines_running(state, asset, rules, t):
                areas.extend(_aircraft_areas(asset, rules))
        elif asset.class_name in rules.vehicle_classes:
            path = _vehicle_path(state, asset, rules)
            if path is not None:
                areas.append(path)
    if state.danger.settings.get("landing_area_clear") and "landing_area" in deck.raw:
        polygon = np.asarray(deck.raw["landing_area"]["polygon"], dtype=float)
        areas.append(ActiveArea(LANDING_AREA_ID, "landing_area", None, None, (polygon,)))
    return sorted(areas, key=lambda area: area.id)


def _person_fields(person: LiveAsset | None, alert: dict[str, Any]) -> dict[str, Any]:
    if person is None:
        return {"person": alert["person"], "role": alert.get("role"), "x": None, "y": None}
    return {"person": person.id, "role": person.role, "x": person.x, "y": person.y}


def alert_transitions(
    state: BoardState, deck: Deck, rules: DangerRules | None = None
) -> list[dict[str, Any]]:
    """The ``alert`` event payloads the picture calls for now, ends first, each in key order:
    ``{"action": "start" | "end", "key", "kind", "area", "source", "source_class", "person",
    "role", "x", "y", "depth_m"}`` (x, y the person's deck position [m], null once gone;
    ``depth_m`` how far inside the area, negative outside, null when either is gone) plus, for an
    end, ``reason`` (``left the area``, ``area inactive``, ``person gone``) and ``started_seq``."""
    rules = rules or load_rules()
    areas = {area.id: area for area in active_areas(state, deck, rules)}
    people = {a.id: a for a, _ in state.shown_assets() if a.class_name in PERSON_CLASSES}
    events: list[dict[str, Any]] = []
    for key in sorted(state.danger.alerts):
        alert = state.danger.alerts[key]
        area, person = areas.get(alert["area"]), people.get(alert["person"])
        depth = None if area is None or person is None else round(area.depth(person.x, person.y), 3)
        if area is None:
            reason = "area inactive"
        elif person is None:
            reason = "person gone"
        elif depth < -rules.exit_margin_m:
            reason = "left the area"
        else:
            continue
        fields = {name: alert[name] for name in AREA_FIELDS}
        events.append(
            {"action": "end", **fields, **_person_fields(person, alert), "depth_m": depth,
             "reason": reason, "started_seq": alert["seq"]}
        )  # fmt: skip
    starts = []
    crowd = list(people.values())
    points = np.array([[p.x, p.y] for p in crowd], dtype=float).reshape(-1, 2)
    for area in areas.values():
        for person, near in zip(crowd, area.may_hold(points), strict=True):
            key = f"{area.id}/{person.id}"
            if not near or key in state.danger.alerts:
                continue
            depth = round(area.depth(person.x, person.y), 3)
            if depth >= 0.0:
                starts.append(
                    {"action": "start", "key": key, "kind": area.kind, "area": area.id, "source": area.source,
                     "source_class": area.source_class, **_person_fields(person, {}), "depth_m": depth}
                )  # fmt: skip
    return events + sorted(starts, key=lambda event: event["key"])


def alert_ends(state: BoardState, reason: str) -> list[dict[str, Any]]:
    """``end`` payloads (as :func:`alert_transitions` makes them) for every open alert, in key
    order, with ``reason`` (e.g. ``run ended``) and no position."""
    ends = []
    for key in sorted(state.danger.alerts):
        alert = state.danger.alerts[key]
        fields = {name: alert.get(name) for name in AREA_FIELDS}
        ends.append(
            {"action": "end", **fields, **_person_fields(None, alert), "depth_m": None, "reason": reason,
             "started_seq": alert["seq"]}
        )  # fmt: skip
    return ends


def alert_json(alert: dict[str, Any]) -> dict[str, Any]:
    """An open alert as the picture and ``GET /api/alerts`` give it (:class:`AlertOut`)."""
    return {
        **{name: alert[name] for name in (*AREA_FIELDS, "person")},
        "role": alert.get("role"),
        "start_seq": alert["seq"],
        "start_t": alert["t"],
        "start_wall": alert["wall"],
    }


def danger_picture(state: BoardState, deck: Deck, rules: DangerRules | None = None) -> dict[str, Any]:
    """The ``danger`` object of the picture (:class:`DangerOut`): the operator settings, every
    active area with its deck polygons [m, to the centimetre: they are for drawing] and whether
    someone is inside, the open alerts (oldest first) and the ids of the people they name."""
    open_alerts = sorted(state.danger.alerts.values(), key=lambda alert: alert["seq"])
    alerted = {alert["area"] for alert in open_alerts}
    return {
        "landing_area_clear": bool(state.danger.settings.get("landing_area_clear")),
        "areas": [
            {
                "id": area.id,
                "kind": area.kind,
                "source": area.source,
                "source_class": area.source_class,
                "polygons": [np.round(polygon, 2).tolist() for polygon in area.polygons],
                "alerted": area.id in alerted,
            }
            for area in active_areas(state, deck, rules)
        ],
        "alerts": [alert_json(alert) for alert in open_alerts],
        "people": sorted({alert["person"] for alert in open_alerts}),
    }


def alert_event_json(event: Event) -> dict[str, Any]:
    """An alert event as ``GET /api/alerts`` lists it (``AlertEventOut``)."""
    payload = event.payload
    fields = ("action", *AREA_FIELDS, "person", "role", "x", "y")
    return {
        "seq": event.seq,
        "t": event.t,
        "wall": event.wall,
        **{name: payload.get(name) for name in fields},
        "depth_m": payload.get("depth_m"),
        "reason": payload.get("reason"),
        "started_seq": payload.get("started_seq"),
    }
