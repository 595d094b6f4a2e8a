"""The Ouija board web app (SPEC 4a): FastAPI routes over a :class:`BoardService`.

Reading is open: ``GET /`` (the page), ``/api/state``, ``/api/derived``, ``/api/history?t=&run=``,
``/api/runs``, ``/api/runs/{run}/corrections?after=``, ``/api/corrections``, ``/api/deck``,
``/api/classes``, ``/api/alerts`` (danger alerts, :mod:`patriot.board.danger_routes`),
``/api/coverage`` (the cameras' deck coverage, :mod:`patriot.board.coverage_layer`) and the
``/ws`` WebSocket, which sends the current picture at once and then every change. Every write needs
``Authorization: Bearer TOKEN`` (401 without, 403 with a wrong token, compared in constant time):
``POST /api/runs``, ``POST /api/runs/{run}/poses``, ``POST /api/runs/{run}/health`` (a live feed's
camera health), ``POST /api/poses``, ``POST
/api/assets/{id}/label``, ``POST /api/assets/{id}/markers``, ``POST
/api/corrections/{place,move,remove,merge,undo}`` (a refused correction is 404, 409 or 422 with a
one-line reason), ``POST /api/danger/landing-area``, ``POST /api/auth`` (checks a token). A refused write is logged
(logger ``patriot.board``) and kept in the store's audit table with the client's address and the
route. The token is checked before the body is read; bodies over ``max_body_bytes`` get 413,
malformed JSON or fields 422; a record older than its run's latest is 409.
"""

from __future__ import annotations

import asyncio
import hmac
import logging
import sqlite3
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, TypeVar

from fastapi import Depends, FastAPI, HTTPException, Query, Request, WebSocket, WebSocketDisconnect
from fastapi import Path as PathParam
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ValidationError

from patriot.board.correction_plans import UnknownAsset
from patriot.board.corrections import CorrectionRefused
from patriot.board.coverage_layer import CoverageLayer, add_coverage_routes
from patriot.board.danger_routes import add_danger_routes
from patriot.board.danger_schemas import DangerStateOut
from patriot.board.log_records import RunConflict
from patriot.board.schemas import (
    ASSET_ID_PATTERN,
    CORRECTION_BODIES,
    ClassInfo,
    CorrectionOut,
    CorrectionsOut,
    DerivedOut,
    HealthIn,
    LabelIn,
    MarkersIn,
    PosesIn,
    RunId,
    RunIn,
    RunOut,
    RunsOut,
)
from patriot.board.service import BoardService, OutOfOrder, UnknownRun
from patriot.board.state import class_info

STATIC_DIR = Path(str(resources.files("patriot") / "board" / "static"))
MAX_BODY_BYTES = 1_000_000
#: The OpenAPI description of each ``POST /api/corrections/{action}``.
CORRECTION_DESCRIPTIONS = {
    "place": "Place an asset the feed does not show, at the operator's pose.",
    "move": "Correct an asset's pose; shown there until the feed answers.",
    "remove": "Remove a false asset: hidden until the removal is undone.",
    "merge": "Merge two tracks that are one aircraft into the older one.",
    "undo": "Undo a correction of the current run (default: the newest).",
}

_SECURITY_HEADERS = {
    "X-Content-Type-Options": "nosniff",
    "X-Frame-Options": "DENY",
    "Referrer-Policy": "no-referrer",
    "Content-Security-Policy": "default-src 'self'; connect-src 'self'; img-src 'self' data:; "
    "frame-ancestors 'none'",
}


ModelT = TypeVar("ModelT", bound=BaseModel)
AssetIdPath = Annotated[str, PathParam(pattern=ASSET_ID_PATTERN, description="track id")]
RunIdPath = Annotated[str, PathParam(pattern=ASSET_ID_PATTERN, description="run id")]
log = logging.getLogger("patriot.board")


_bearer = HTTPBearer(auto_error=False)


class TokenCheck:
    """The write guard: 401 without a bearer token, 403 with a wrong one (constant-time compare).

    Each refusal goes to the log (``patriot.board``, warning) and to the store's audit table:
    the client's address, the method and path, the status.
    """

    def __init__(self, token: str, service: BoardService) -> None:
        self._expected = token.encode()
        self._service = service

    def __call__(
        self, request: Request, credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)]
    ) -> None:
        if credentials is None:
            self._refuse(request, 401, "no bearer token")
            raise HTTPException(
                401, "write access needs 'Authorization: Bearer TOKEN'", {"WWW-Authenticate": "Bearer"}
            )
        if not hmac.compare_digest(credentials.credentials.encode(), self._expected):
            self._refuse(request, 403, "wrong token")
            raise HTTPException(403, "wrong board token")

    def _refuse(self, request: Request, status: int, why: str) -> None:
        client = _client(request)
        route = f"{request.method} {request.url.path}"
        log.warning("write refused: HTTP %d %s from %s (%s)", status, route, client, why)
        try:
            self._service.store.log_rejected(status, client, route, why)
        except sqlite3.Error as exc:  # the refusal stands; only its audit row is lost
            log.error("could not record the refused write in the audit table: %s", exc)


def _parse_body(model: type[ModelT], body: bytes) -> ModelT:
    """Validate a JSON body with pydantic; any problem is FastAPI's 422 with the field named."""
    try:
        return model.model_validate_json(body)
    except ValidationError as exc:
        problems = [
            {"type": e["type"], "loc": ["body", *e["loc"]], "msg": e["msg"]}
            for e in exc.errors(include_url=False, include_context=False, include_input=False)
        ]
        raise RequestValidationError(problems) from None


def create_app(
    service: BoardService,
    token: str,
    max_body_bytes: int = MAX_BODY_BYTES,
    title: str = "PATRIOT board",
    coverage: CoverageLayer | None = None,
) -> FastAPI:
    """The board app over ``service``; writes need ``token``. ``app.state.board`` is the service;
    ``coverage`` (if given) is served at ``GET /api/coverage``."""
    if not token:
        raise ValueError("the board needs a non-empty token")
    # No Swagger page: it loads its script from a CDN, which the ship has not and the CSP forbids.
    app = FastAPI(
        title=title,
        max_body_size=max_body_bytes,
        docs_url=None,
        redoc_url=None,
        openapi_url="/api/openapi.json",
    )
    app.state.board = service

    operator = [Depends(TokenCheck(token, service))]

    @app.middleware("http")
    async def security_headers(request: Request, call_next: Any) -> Response:
        response = await call_next(request)
        for name, value in _SECURITY_HEADERS.items():
            response.headers.setdefault(name, value)
        return response

    @app.get("/", include_in_schema=False)
    def page() -> FileResponse:
        return FileResponse(STATIC_DIR / "index.html", headers={"Cache-Control": "no-cache"})

    app.mount("/static", StaticFiles(directory=STATIC_DIR), name="static")

    @app.get("/api/state", response_model=DangerStateOut, response_model_by_alias=True)
    def get_state() -> dict[str, Any]:
        """The current deck picture: assets with pose, track state, labels, markers; derived facts."""
        return service.state()

    @app.get("/api/derived", response_model=DerivedOut)
    def get_derived() -> dict[str, Any]:
        """Zone occupancy, catapults and elevators occupied or free, the foul-deck alert."""
        return service.state()["derived"]

    @app.get("/api/history", response_model=DangerStateOut, response_model_by_alias=True)
    def get_history(
        t: Annotated[float, Query(allow_inf_nan=False, description="board time [s]")],
        run: Annotated[RunId | None, Query(description="run id (default: the current run)")] = None,
    ) -> Any:
        """A run's deck picture at its past board time ``t``, replayed from the event log."""
        return service.history(t, run)

    @app.get("/api/runs", response_model=RunsOut)
    def get_runs() -> dict[str, Any]:
        """Every feed run in the log, oldest first, and which one the board shows live."""
        return {"current": service.current_run, "runs": service.runs()}

    @app.post("/api/runs", dependencies=operator, response_model=RunOut)
    async def post_run(request: Request) -> dict[str, Any]:
        """Register a feed run (its id, start time, source) and show it live from now on."""
        run = _parse_body(RunIn, await request.body())
        run_id = await asyncio.to_thread(service.start_run, run.id, run.started_wall, run.source)
        return next(r for r in service.runs() if r["id"] == run_id)

    @app.post("/api/runs/{run_id}/poses", dependencies=operator)
    async def post_run_poses(request: Request, run_id: RunIdPath) -> dict[str, int]:
        """Log one poses record of run ``run_id``; 409 when older than the run's latest. Replies
        ``{"seq": N, "corrections_seq": M}``, M the seq of the run's newest correction."""
        record = _parse_body(PosesIn, await request.body())
        return await asyncio.to_thread(service.post_poses, record, run_id)

    @app.post("/api/runs/{run_id}/health", dependencies=operator)
    async def post_run_health(request: Request, run_id: RunIdPath) -> dict[str, bool]:
        """Show the cameras' health of run ``run_id`` now (a live feed sends it a few times a
        second, beside its records; not logged). Replies ``{"shown": bool}``: false when the run
        is not the one shown live, or the message is older than the one shown."""
        health = _parse_body(HealthIn, await request.body())
        return await asyncio.to_thread(service.post_health, health, run_id)

    @app.get("/api/runs/{run_id}/corrections", response_model=CorrectionsOut)
    def get_run_corrections(
        run_id: RunIdPath, after: Annotated[int, Query(ge=0, description="only those after this seq")] = 0
    ) -> dict[str, Any]:
        """The run's operator corrections after ``after``, oldest first: the audit trail (who,
        when, before, after) and what a feed applies to its tracker."""
        return service.corrections(run_id, after)

    @app.get("/api/corrections", response_model=CorrectionsOut)
    def get_corrections(after: Annotated[int, Query(ge=0)] = 0) -> dict[str, Any]:
        """The current run's operator corrections after ``after``, oldest first."""
        return service.corrections(None, after)

    @app.get("/api/deck")
    def get_deck() -> dict[str, Any]:
        """The deck data file the page draws (outline, island, landing area, catapults, zones)."""
        return service.deck.raw

    @app.get("/api/classes", response_model=dict[str, ClassInfo])
    def get_classes(names: Annotated[str, Query(max_length=2000, pattern=r"^[A-Za-z0-9_,\-]*$")] = "") -> Any:
        """Drawing sizes [m] of the asset classes now on the deck (and of ``names``, comma-separated)."""
        wanted = {a["class"] for a in service.state()["assets"]} | {n for n in names.split(",") if n}
        return {name: class_info(name) for name in sorted(wanted)}

    @app.post("/api/auth", status_code=204, dependencies=operator)
    def check_token() -> None:
        """204 when the bearer token is the board's (the page's operator sign-in)."""

    @app.post("/api/poses", dependencies=operator)
    async def post_poses(request: Request) -> dict[str, int]:
        """Log and show one poses record (SPEC 3) of a writer that registers no run; committed
        before the reply."""
        record = _parse_body(PosesIn, await request.body())
        return await asyncio.to_thread(service.post_poses, record)

    @app.post("/api/assets/{asset_id}/label", dependencies=operator)
    async def post_label(request: Request, asset_id: AssetIdPath) -> dict[str, int]:
        """Attach a side number / squadron to a track id; it then follows the id."""
        label = _parse_body(LabelIn, await request.body())
        return {"seq": await _operator(service.set_label, asset_id, label)}

    @app.post("/api/assets/{asset_id}/markers", dependencies=operator)
    async def post_markers(request: Request, asset_id: AssetIdPath) -> dict[str, int]:
        """Set status markers (down, fuel, ordnance, launch_wave, chained, engine_turning)."""
        markers = _parse_body(MarkersIn, await request.body())
        return {"seq": await _operator(service.set_markers, asset_id, markers)}

    def correction_route(action: str, model: type[BaseModel], description: str) -> None:
        async def post_correction(request: Request) -> dict[str, Any]:
            body = _parse_body(model, await request.body())
            return await asyncio.to_thread(service.correct, action, body, _client(request))

        post_correction.__doc__ = description
        app.post(
            f"/api/corrections/{action}",
            dependencies=operator,
            response_model=CorrectionOut,
            name=f"correction_{action}",
            openapi_extra={
                "requestBody": {"content": {"application/json": {"schema": model.model_json_schema()}}}
            },
        )(post_correction)

    for action, body_model in CORRECTION_BODIES.items():
        correction_route(action, body_model, CORRECTION_DESCRIPTIONS[action])

    add_danger_routes(app, service, operator, _parse_body, _client)  # /api/alerts, /api/danger/...
    add_coverage_routes(app, coverage)  # /api/coverage

    @app.websocket("/ws")
    async def push(websocket: WebSocket) -> None:
        """The current picture at once, then each change: ``{"type": "state", "state": {...}}``."""
        await websocket.accept()
        subscriber = service.hub.subscribe()
        receiver: asyncio.Task[None] | None = None
        try:
            sent = service.pictures
            await websocket.send_text(service.message())
            receiver = asyncio.create_task(_drain(websocket))
            while not receiver.done():
                waiter = asyncio.create_task(subscriber.next_message(sent))
                await asyncio.wait({waiter, receiver}, return_when=asyncio.FIRST_COMPLETED)
                if waiter.done():
                    sent, text = waiter.result()
                    await websocket.send_text(text)
                else:
                    waiter.cancel()
        except (WebSocketDisconnect, RuntimeError):
            pass
        finally:
            service.hub.unsubscribe(subscriber)
            if receiver is not None:
                receiver.cancel()

    @app.exception_handler(UnknownAsset)
    async def unknown_asset(_: Request, exc: UnknownAsset) -> JSONResponse:
        detail = f"no asset {exc.args[0]!r} has been on the board in the current run"
        return JSONResponse({"detail": detail}, status_code=404)

    @app.exception_handler(UnknownRun)
    async def unknown_run(_: Request, exc: UnknownRun) -> JSONResponse:
        detail = f"no run {exc.args[0]!r} on this board: register it with POST /api/runs"
        return JSONResponse({"detail": detail}, status_code=404)

    @app.exception_handler(CorrectionRefused)
    async def correction_refused(_: Request, exc: CorrectionRefused) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=exc.status)

    @app.exception_handler(OutOfOrder)
    async def out_of_order(_: Request, exc: OutOfOrder) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=409)

    @app.exception_handler(RunConflict)
    async def run_conflict(_: Request, exc: RunConflict) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=409)

    return app


def _client(request: Request) -> str:
    """The client's address, ``host:port`` (what the audit keeps when no operator name is given)."""
    return "unknown" if request.client is None else f"{request.client.host}:{request.client.port}"


async def _operator(action: Any, asset_id: str, fields: BaseModel) -> int:
    return await asyncio.to_thread(action, asset_id, fields)


async def _drain(websocket: WebSocket) -> None:
    """Read (and ignore) what a page sends until it disconnects."""
    while True:
        message = await websocket.receive()
        if message["type"] == "websocket.disconnect":
            return
