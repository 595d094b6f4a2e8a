"""Pydantic models of the danger alerts on the board's HTTP interface (:mod:`patriot.board.danger`)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, StrictBool

from patriot.board.schemas import OperatorName, RunId, StateOut

#: An area's kind: ``intake``, ``exhaust``, ``rotor``, ``propeller`` (an aircraft type's, as the
#: danger data file names them: a new kind there is a new kind here), ``vehicle_path``,
#: ``landing_area``.
AreaKind = str


class DangerAreaOut(BaseModel):
    """An active danger area: ``id`` (``SOURCE/KIND``; ``deck/landing_area``), its kind, the asset
    it belongs to (null for the landing area) and its class, its polygons in deck metres (SPEC 1;
    several for one area, e.g. an F/A-18's two intakes), and whether a person is inside."""

    id: str
    kind: AreaKind
    source: str | None
    source_class: str | None
    polygons: list[list[list[float]]]
    alerted: bool


class AlertSubject(BaseModel):
    """What an alert is about: ``key`` (``AREA/PERSON``), the area (its kind, id, asset and class),
    the person and the jersey role read."""

    key: str
    kind: AreaKind
    area: str
    source: str | None
    source_class: str | None
    person: str
    role: str | None


class AlertOut(AlertSubject):
    """An open alert (:class:`AlertSubject`) and the seq, board time [s] and wall time [Unix s] it
    started."""

    start_seq: int
    start_t: float
    start_wall: float


class DangerOut(BaseModel):
    """The ``danger`` object of the picture: the operator's landing-area setting, the active
    areas, the open alerts (oldest first) and the ids of the people they name."""

    landing_area_clear: bool
    areas: list[DangerAreaOut]
    alerts: list[AlertOut]
    people: list[str]


class AlertEventOut(AlertSubject):
    """One alert event of the log: the alert (:class:`AlertSubject`), ``seq``, board time ``t``
    [s], ``wall`` [Unix s], ``action`` (``start`` or ``end``), the person's deck position [m] (null
    once gone), ``depth_m`` (how far inside the area, m; negative outside, null when either is
    gone), and for an end its ``reason`` (``left the area``, ``area inactive``, ``person gone``,
    ``run ended``) and ``started_seq``."""

    seq: int
    t: float
    wall: float
    action: Literal["start", "end"]
    x: float | None
    y: float | None
    depth_m: float | None
    reason: str | None = None
    started_seq: int | None = None


class AlertsOut(BaseModel):
    """``GET /api/alerts``: the run, the seq of its newest alert event (0: none), the alerts open
    now (the current run only) and the alert events after ``after``, oldest first."""

    run: str | None
    last: int
    active: list[AlertOut]
    events: list[AlertEventOut]


class LandingAreaIn(BaseModel):
    """``POST /api/danger/landing-area``: whether the landing area is to be kept clear of people
    (alerts for anyone inside while true), and the operator's name for the log."""

    model_config = ConfigDict(extra="forbid")

    clear: StrictBool
    operator: OperatorName | None = None
    run: RunId | None = Field(
        default=None, description="the run the operator sees (default: the current run)"
    )


class DangerStateOut(StateOut):
    """``GET /api/state`` and ``GET /api/history``: the deck picture with its ``danger`` object."""

    danger: DangerOut | None = None
