"""Serve the digital Ouija board: a live top-down deck map in the browser, fed by the tracker.

Open the printed URL in a browser: the deck is drawn from the deck data file, each aircraft as a
to-scale silhouette at its tracked pose (dashed and faded when predicted or not seen recently),
people and equipment as their own symbols; a side panel shows the catapults, elevators, zones and
the FOUL DECK alert, and lets an operator (after entering the token) set side numbers, squadrons
and status markers. The history slider replays the deck at any past time.

Inputs: poses records (SPEC 3) POSTed to /api/poses by `patriot track --board URL --board-token
TOKEN`, or a poses file replayed with --replay. Writes need the token: --token, else
$PATRIOT_BOARD_TOKEN, else a new one is made and printed. Reading is open to anyone who can reach
the address, so the board binds to 127.0.0.1 unless --host says otherwise.

Output: every pose update and operator action is appended to an SQLite event log (--db; default
board.sqlite3 in the user's data directory), committed before the reply; restarting on the same
--db brings the board back as it was. API: GET /api/state, /api/derived, /api/history?t=SECONDS,
/api/deck, /api/openapi.json (the schema); WebSocket /ws pushes every change.

examples:
  patriot board                                   # prints the URL and a fresh operator token
  patriot board --port 8080 --token s3cret --db runs/board.sqlite3
  patriot board --replay runs/demo/truth.jsonl --speed 2 --loop --db /tmp/replay.sqlite3
"""

from __future__ import annotations

import argparse
import os
import secrets
import socket
import sys
import threading
from pathlib import Path

from patriot.errors import PatriotError

HELP = "serve the live Ouija board web app (deck map, operator markers, history)"
TOKEN_ENV = "PATRIOT_BOARD_TOKEN"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--db", type=Path, help="event log file (default: board.sqlite3 in the user data dir)"
    )
    parser.add_argument(
        "--host", default="127.0.0.1", help="address to bind (default 127.0.0.1: this machine only)"
    )
    parser.add_argument("--port", type=int, default=8000, help="TCP port (default 8000; 0 = any free port)")
    parser.add_argument("--token", help=f"operator/feed write token (default: ${TOKEN_ENV}, else a new one)")
    parser.add_argument(
        "--replay", type=Path, metavar="POSES.jsonl", help="feed this poses file into the board"
    )
    parser.add_argument("--speed", type=float, default=1.0, help="replay speed, times real time (default 1)")
    parser.add_argument("--loop", action="store_true", help="repeat the replay until stopped")
    parser.add_argument(
        "--stale-after", type=float, default=1.0, metavar="S", help="draw an asset as stale after S s unseen"
    )


def _bind(host: str, port: int) -> socket.socket:
    """Bind the listening socket here, so a busy port is a one-line error, not a server traceback."""
    if not 0 <= port <= 65535:
        raise PatriotError(f"--port {port}: must be 0..65535")
    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise PatriotError(f"--host {host!r}: cannot resolve ({exc.strerror})") from None
    family, kind, proto, _, address = infos[0]
    sock = socket.socket(family, kind, proto)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind(address)
    except OSError as exc:
        sock.close()
        raise PatriotError(f"cannot listen on {host}:{port} ({exc.strerror}); pick another --port") from None
    sock.listen(128)
    return sock


def run(args: argparse.Namespace) -> int:
    import uvicorn

    from patriot.board.app import create_app
    from patriot.board.replay import load_poses_file, replay_poses
    from patriot.board.service import BoardService
    from patriot.board.store import EventStore, default_db_path

    if args.speed <= 0:
        raise PatriotError(f"--speed {args.speed}: must be > 0")
    records = load_poses_file(args.replay) if args.replay else None
    token = args.token or os.environ.get(TOKEN_ENV) or ""
    generated = not token
    if generated:
        token = secrets.token_urlsafe(18)
    db_path = args.db or default_db_path()
    service = BoardService(EventStore(db_path), stale_after_s=args.stale_after, progress=True)
    app = create_app(service, token)
    sock = _bind(args.host, args.port)
    host, port = sock.getsockname()[:2]
    shown_host = f"[{host}]" if ":" in host else host
    print(f"patriot board: http://{shown_host}:{port}/  (event log {db_path}, {len(service.store)} events)")
    if generated:
        print(f"patriot board: operator token (also for --board-token): {token}")
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"patriot board: warning: listening on {args.host}: anyone who can reach it can read the board")
    sys.stdout.flush()

    stop = threading.Event()
    if records is not None:
        feeder = threading.Thread(
            target=replay_poses,
            args=(service, records),
            kwargs={"speed": args.speed, "loop": args.loop, "stop": stop},
            name="board-replay",
            daemon=True,
        )
        feeder.start()
        print(f"patriot board: replaying {args.replay} ({len(records)} records, speed {args.speed:g})")
    config = uvicorn.Config(app, log_level="warning", ws_max_size=1_000_000, timeout_graceful_shutdown=2)
    try:
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        stop.set()
        sock.close()
        service.store.close()
    return 0
