"""The board's picture of the deck, built by replaying the event log, and the facts derived from it.

:class:`BoardState` applies events (poses records, operator labels, markers and corrections) in
log order; the corrections' overlays and hidden ids are :mod:`patriot.board.corrections`'.
A fused poses record (``camera`` null) is the whole picture at its time: assets it does not list
leave the deck. A per-camera record updates only the assets it lists; those not updated for
``drop_after_s`` of board time leave. Operator labels and markers are keyed by the track id and are
kept when the asset leaves, so they follow the id when it comes back.

:func:`derive_facts` turns positions into what the deck crew asks: which zone holds what, each
catapult and elevator occupied or free, and the foul deck (any asset's footprint overlapping the
landing area). A zone holds the points :meth:`~patriot.assets.Zone.contains` finds in it (OpenCV's
``pointPolygonTest``); a footprint fouls the landing area when they overlap with a positive area
(OpenCV's ``intersectConvexConvex``: both are convex, a rectangle on every carrier).
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass, field
from functools import lru_cache
from typing import Any

import cv2
import numpy as np

from patriot.assets import Deck, aircraft_classes, load_aircraft
from patriot.board.corrections import CorrectionLayer
from patriot.board.danger_state import DANGER_EVENT_KINDS, DangerState
from patriot.board.log_records import Event
from patriot.board.schemas import ClassInfo, Markers
from patriot.errors import PatriotError

#: Board time [s] after which an asset not seen (or only predicted) is drawn as stale.
STALE_AFTER_S = 1.0
#: Board time [s] after which an asset no per-camera record updated leaves the deck.
DROP_AFTER_S = 60.0

PERSON_CLASSES = {"person", "crew", "deck_crew"}
#: Version of :meth:`BoardState.to_json`; snapshots of another version are ignored (replayed instead).
STATE_VERSION = 5
#: Footprints (length along the front, width) in metres of support equipment without a model file.
EQUIPMENT_SIZES = {
    "tow_tractor": (3.6, 2.2),
    "tractor": (3.6, 2.2),
    "fuel_truck": (7.5, 2.5),
    "crash_crane": (9.0, 3.5),
    "forklift": (3.2, 1.3),
    "spotting_dolly": (2.6, 1.6),
}
GENERIC_EQUIPMENT_SIZE = (3.0, 2.0)
PERSON_SIZE = (0.6, 0.6)


@lru_cache(maxsize=64)
def class_info(class_name: str) -> ClassInfo:
    """Drawing footprint of an asset class: aircraft from their model file, others from tables."""
    if class_name in aircraft_classes():
        model = load_aircraft(class_name)
        shape = model.raw.get("shape")
        if shape is None:
            lowered = class_name.lower()
            shape = "helicopter" if lowered.startswith(("mh60", "sh60", "heli")) else "fighter"
            shape = "turboprop" if lowered.startswith(("e2", "c2")) else shape
        return ClassInfo(
            category="aircraft",
            shape=str(shape),
            length=model.length,
            span=model.span,
            span_folded=float(model.raw.get("span_folded", model.span)),
        )
    if class_name in PERSON_CLASSES:
        length, span = PERSON_SIZE
        return ClassInfo(category="person", shape="person", length=length, span=span, span_folded=span)
    length, span = EQUIPMENT_SIZES.get(class_name, GENERIC_EQUIPMENT_SIZE)
    return ClassInfo(category="equipment", shape="equipment", length=length, span=span, span_folded=span)


def footprint(class_name: str, x: float, y: float, yaw_deg: float | None, wings: str | None) -> np.ndarray:
    """(4, 2) deck-frame corners [m] of the asset's bounding rectangle at its pose."""
    info = class_info(class_name)
    half_length = info.length / 2.0
    half_span = (info.span_folded if wings == "folded" else info.span) / 2.0
    corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float) * [half_length, half_span]
    yaw = math.radians(yaw_deg or 0.0)
    rotation = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
    return corners @ rotation.T + [x, y]


@dataclass
class LiveAsset:
    """An asset on the deck now: pose (x, y [m], yaw [deg]) and its track state."""

    id: str
    class_name: str
    x: float
    y: float
    yaw_deg: float | None
    confidence: float
    state: str
    predicted: bool
    last_seen_t: float
    updated_t: float
    wings: str | None = None
    role: str | None = None  # a person's jersey colour (SPEC 3)


@dataclass
class FeedStatus:
    """The live feed as its latest record told it (``patriot live``): capture and receive times
    [Unix s], the writer's latency [s] and processed rate [Hz], and each camera's health (dicts of
    :class:`patriot.board.schemas.CameraHealthIn` fields) taken at ``cameras_t``."""

    capture_t: float | None
    received_t: float
    latency_s: float | None
    processed_hz: float | None
    cameras: list[dict[str, Any]]
    cameras_t: float | None = None  # when the record's camera health was taken [Unix s]


@dataclass(frozen=True)
class CameraHealthMessage:
    """The newest camera-health message of the current run (``POST /api/runs/{run}/health``,
    kept in memory, not in the event log): when it was taken and when it arrived [Unix s], the
    feed's processed rate then [Hz], and each camera (dicts of
    :class:`patriot.board.schemas.HealthCameraIn` fields)."""

    measured_t: float
    received_t: float
    processed_hz: float | None
    cameras: list[dict[str, Any]]


@dataclass
class BoardState:
    """One run's deck picture after its events up to ``seq``; ``t`` is the board time [s] of the
    last, ``events`` how many were applied, ``received_t`` when the last poses record reached the
    board [Unix s]."""

    t: float | None = None
    frame: int | None = None
    seq: int = 0
    events: int = 0
    received_t: float | None = None
    assets: dict[str, LiveAsset] = field(default_factory=dict)
    labels: dict[str, dict[str, str]] = field(default_factory=dict)
    markers: dict[str, dict[str, Any]] = field(default_factory=dict)
    known_ids: set[str] = field(default_factory=set)
    feed: FeedStatus | None = None
    first_seen: dict[str, float] = field(default_factory=dict)
    corrections: CorrectionLayer = field(default_factory=CorrectionLayer)
    danger: DangerState = field(default_factory=DangerState)  # motion, open alerts (danger_state.py)

    def copy(self) -> BoardState:
        return copy.deepcopy(self)

    def to_json(self) -> dict[str, Any]:
        """Everything needed to resume replaying after ``seq`` (see :meth:`from_json`)."""
        return {
            "t": self.t,
            "frame": self.frame,
            "seq": self.seq,
            "events": self.events,
            "received_t": self.received_t,
            "assets": [asdict(a) for a in self.assets.values()],
            "labels": self.labels,
            "markers": self.markers,
            "known_ids": sorted(self.known_ids),
            "feed": None if self.feed is None else asdict(self.feed),
            "first_seen": self.first_seen,
            "corrections": self.corrections.to_json(),
            "danger": self.danger.to_json(),
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> BoardState:
        return cls(
            t=data["t"],
            frame=data["frame"],
            seq=int(data["seq"]),
            events=int(data["events"]),
            received_t=data["received_t"],
            assets={a["id"]: LiveAsset(**a) for a in data["assets"]},
            labels=data["labels"],
            markers=data["markers"],
            known_ids=set(data["known_ids"]),
            feed=None if data.get("feed") is None else FeedStatus(**data["feed"]),
            first_seen=dict(data["first_seen"]),
            corrections=CorrectionLayer.from_json(data["corrections"]),
            danger=DangerState.from_json(data.get("danger")),
        )

    def apply(self, event: Event) -> None:
        """Apply one logged event (events must come in ``seq`` order)."""
        self.seq = event.seq
        self.events += 1
        self.t = event.t if self.t is None else max(self.t, event.t)
        if event.kind == "poses":
            self.received_t = event.wall
            self._apply_poses(event.payload)
            self.danger.observe(float(event.payload["t"]), self.assets.values())
            self.corrections.answer(event.payload)
            if "cameras" in event.payload or "capture_t" in event.payload:
                self.feed = FeedStatus(
                    capture_t=event.payload.get("capture_t"),
                    received_t=event.wall,
                    latency_s=event.payload.get("latency_s"),
                    processed_hz=event.payload.get("processed_hz"),
                    cameras=list(event.payload.get("cameras") or []),
                    cameras_t=event.payload.get("cameras_t"),
                )
        elif event.kind == "label":
            label = self.labels.setdefault(event.payload["id"], {"side_number": "", "squadron": ""})
            label.update({k: v for k, v in event.payload.items() if k != "id"})
        elif event.kind == "markers":
            marks = self.markers.setdefault(event.payload["id"], Markers().model_dump())
            marks.update({k: v for k, v in event.payload.items() if k != "id"})
        elif event.kind == "correction":
            if event.payload["action"] == "place":
                self.known_ids.add(event.payload["id"])
                self.first_seen.setdefault(event.payload["id"], event.t)
            on_feed = self.assets.__contains__
            self.corrections.apply(event.seq, event.t, event.payload, self.shown_asset, on_feed, self.labels)
        elif event.kind in DANGER_EVENT_KINDS:
            self.danger.apply(event.seq, event.t, event.wall, event.kind, event.payload)

    def shown_asset(self, asset_id: str) -> dict[str, Any] | None:
        """The asset as the picture shows it (:class:`LiveAsset` fields): where a correction put
        it, else the feed's; None when hidden or not on the deck."""
        if asset_id in self.corrections.hidden:
            return None
        overlay = self.corrections.overlays.get(asset_id)
        if overlay is not None:
            return dict(overlay.asset)
        asset = self.assets.get(asset_id)
        return None if asset is None else asdict(asset)

    def shown_assets(self) -> list[tuple[LiveAsset, str | None]]:
        """Every asset the picture shows, by id, with the kind of correction that placed it there
        (``placed``, ``moved``, ``restored``) or None for the feed's own pose."""
        layer = self.corrections
        shown: dict[str, tuple[LiveAsset, str | None]] = {
            a.id: (a, None) for a in self.assets.values() if a.id not in layer.hidden
        }
        for asset_id, overlay in layer.overlays.items():
            if asset_id not in layer.hidden:
                shown[asset_id] = (LiveAsset(**overlay.asset), overlay.kind)
        return [shown[asset_id] for asset_id in sorted(shown)]

    def _apply_poses(self, record: dict[str, Any]) -> None:
        t = float(record["t"])
        self.frame = int(record["frame"])
        fused = record.get("camera") is None
        listed = set()
        for pose in record["assets"]:
            listed.add(pose["id"])
            self.known_ids.add(pose["id"])
            self.first_seen.setdefault(pose["id"], t)
            predicted = bool(pose.get("predicted") or False)
            previous = self.assets.get(pose["id"])
            last_seen = pose.get("last_seen_t")
            if last_seen is None:
                last_seen = previous.last_seen_t if (predicted and previous) else t
            self.assets[pose["id"]] = LiveAsset(
                id=pose["id"],
                class_name=pose["class"],
                x=float(pose["x"]),
                y=float(pose["y"]),
                yaw_deg=pose.get("yaw_deg"),
                confidence=float(pose.get("confidence", 1.0)),
                state=pose.get("state") or ("coasting" if predicted else "confirmed"),
                predicted=predicted,
                last_seen_t=float(last_seen),
                updated_t=t,
                wings=pose.get("wings"),
                role=pose.get("role"),
            )
        for asset_id in list(self.assets):
            gone = asset_id not in listed and (fused or t - self.assets[asset_id].updated_t > DROP_AFTER_S)
            if gone:
                del self.assets[asset_id]


def overlap_area(convex_a: np.ndarray, convex_b: np.ndarray) -> float:
    """Area shared by two convex polygons (n, 2) and (m, 2), in their unit squared (OpenCV's
    ``intersectConvexConvex``, float32); 0 where they only touch or lie apart."""
    area, _ = cv2.intersectConvexConvex(
        np.asarray(convex_a, dtype=np.float32).reshape(-1, 1, 2),
        np.asarray(convex_b, dtype=np.float32).reshape(-1, 1, 2),
    )
    return float(area)


def landing_area(deck: Deck) -> np.ndarray | None:
    """(n, 2) deck metres: the zone ``landing area``, else the deck file's ``landing_area``; None
    when the deck has neither. One that is not convex is a one-line :class:`PatriotError`."""
    zones = {zone.name: zone for zone in deck.zones}
    if "landing area" in zones:
        polygon = zones["landing area"].polygon
    elif "landing_area" in deck.raw:
        polygon = np.asarray(deck.raw["landing_area"]["polygon"], dtype=float)
    else:
        return None
    if not cv2.isContourConvex(polygon.astype(np.float32).reshape(-1, 1, 2)):
        raise PatriotError(f"deck {deck.name!r}: the landing area must be a convex polygon")
    return polygon


def _named(deck: Deck, key: str) -> list[str]:
    return [item["name"] for item in deck.raw.get(key, [])]


def derive_facts(assets: list[LiveAsset], deck: Deck) -> tuple[dict[str, Any], dict[str, list[str]]]:
    """Zone occupancy (by reference point), catapults/elevators occupied, foul deck (by footprint).

    Returns the ``derived`` object of ``GET /api/state`` (see :class:`schemas.DerivedOut`) and,
    for each asset id, the names of the zones holding its reference point.
    """
    zones: dict[str, list[str]] = {zone.name: [] for zone in deck.zones}
    zones_of: dict[str, list[str]] = {}
    if assets:
        points = np.array([[a.x, a.y] for a in assets])
        for zone in deck.zones:
            zones[zone.name] = [a.id for a, hit in zip(assets, zone.contains(points), strict=True) if hit]
    for name, ids in zones.items():
        for asset_id in ids:
            zones_of.setdefault(asset_id, []).append(name)

    def occupancy(names: list[str]) -> dict[str, dict[str, Any]]:
        return {n: {"occupied": bool(zones.get(n)), "assets": zones.get(n, [])} for n in names}

    landing = landing_area(deck)
    foul = []
    if landing is not None:
        for a in assets:
            if overlap_area(landing, footprint(a.class_name, a.x, a.y, a.yaw_deg, a.wings)) > 0.0:
                foul.append(a.id)
    return {
        "zones": zones,
        "catapults": occupancy(_named(deck, "catapults")),
        "elevators": occupancy(_named(deck, "elevators")),
        "foul_deck": bool(foul),
        "foul_assets": foul,
    }, zones_of


def snapshot(
    state: BoardState,
    deck: Deck,
    time_range: tuple[float | None, float | None],
    stale_after_s: float = STALE_AFTER_S,
    at_t: float | None = None,
    health: CameraHealthMessage | None = None,
) -> dict[str, Any]:
    """The JSON picture of ``GET /api/state`` (see :class:`schemas.StateOut`).

    ``at_t`` [s] is the board time the picture is for (a history query); default the last event's.
    ``health``: the run's newest camera-health message, for the live picture (:func:`feed_json`).
    """
    shown = state.shown_assets()
    live = [a for a, _ in shown]
    derived, zones_of = derive_facts(live, deck)
    t = at_t if at_t is not None else (state.t if state.t is not None else 0.0)
    assets = []
    for a, corrected in shown:
        label = state.labels.get(a.id, {})
        assets.append(
            {
                "id": a.id,
                "class": a.class_name,
                "x": a.x,
                "y": a.y,
                "yaw_deg": a.yaw_deg,
                "confidence": a.confidence,
                "state": a.state,
                "predicted": a.predicted,
                # an operator's pose is current until the feed answers it
                "stale": corrected is None and (a.predicted or (t - a.last_seen_t) > stale_after_s),
                "last_seen_t": a.last_seen_t,
                "wings": a.wings,
                "role": a.role,
                "zones": zones_of.get(a.id, []),
                "side_number": label.get("side_number", ""),
                "squadron": label.get("squadron", ""),
                "markers": state.markers.get(a.id, Markers().model_dump()),
                "corrected": corrected,
            }
        )
    return {
        "t": t,
        "frame": state.frame,
        "seq": state.seq,
        "received_t": state.received_t,
        "t_first": time_range[0],
        "t_last": time_range[1],
        "assets": assets,
        "derived": derived,
        "feed": feed_json(state.feed, health),
        "corrections_seq": state.corrections.last_seq,
    }


def feed_json(feed: FeedStatus | None, health: CameraHealthMessage | None = None) -> dict[str, Any] | None:
    """The ``feed`` object of ``GET /api/state`` (:class:`patriot.board.schemas.FeedOut`): the last
    live record's, with the cameras (and the processed rate) of the camera-health message when
    that was taken after the record's camera health (or the record does not say when)."""
    if feed is None and health is None:
        return None
    record_cameras = [] if feed is None else feed.cameras
    in_step = {c["name"]: bool(c.get("in_step")) for c in record_cameras}
    by_health = {} if health is None else {c["name"]: c for c in health.cameras}
    newer = health is not None and (
        feed is None or feed.cameras_t is None or health.measured_t >= feed.cameras_t
    )
    if newer:
        cameras = [
            {
                "name": c["name"],
                "stale": c["stale"],
                "age_s": c.get("age_s"),
                "in_step": in_step.get(c["name"], False),
                "connected": c.get("connected"),
                "reconnects": c.get("reconnects"),
            }
            for c in health.cameras
        ]
        cameras_t = health.measured_t
    else:
        cameras = [
            {
                **c,
                "connected": by_health.get(c["name"], {}).get("connected"),
                "reconnects": by_health.get(c["name"], {}).get("reconnects"),
            }
            for c in record_cameras
        ]
        cameras_t = None if feed is None else feed.cameras_t
    rate = None if feed is None else feed.processed_hz
    if newer and health.processed_hz is not None:
        rate = health.processed_hz
    capture_t = None if feed is None else feed.capture_t
    received_t = health.received_t if feed is None else feed.received_t
    glass = None if capture_t is None else max(0.0, received_t - capture_t)
    return {
        "capture_t": capture_t,
        "received_t": received_t,
        "glass_to_board_s": glass,
        "latency_s": None if feed is None else feed.latency_s,
        "processed_hz": rate,
        "cameras": cameras,
        "cameras_t": cameras_t,
        "health_received_t": None if health is None else health.received_t,
        "stale_cameras": [c["name"] for c in cameras if c.get("stale")],
    }
