"""PATRIOT's main job on built-in defaults, start to finish.

1. Render the built-in two-aircraft scenario (two F/A-18s crossing the deck, passing each other and
   behind the island, so each is partly and fully hidden from some cameras for a while) through
   the island rig: all 7 cameras.
2. Start the Ouija board and track the render with the default pipeline (``hrnet``, with its
   shipped weights; the oracle where they are missing), fused across cameras and tracked through
   the occlusions: the board follows the poses as they are made, a couple of minutes on a CPU.
   The oracle (true keypoints + noise: the geometry's limit) is tracked after it, as a reference.
3. Print the evaluation table (SPEC 5), write the report with its plots, and overlays of the
   followed pipeline's keypoints and tracked poses against the truth on six time steps' images.
4. Serve the board replaying the tracked poses (Ctrl-C to stop; --no-board: no board at all, stop
   after the table).

--all-pipelines makes the table of every pipeline whose weights ship, and of the oracle with both
solvers and two noise levels: tens of minutes on a CPU, so the demo first times one time step of
each pipeline here and prints how long the table will take. --pipelines names the rows instead.

With --live, steps 2–4 are the live system instead: the board starts, and the render is played as
7 live camera streams (looping, at the scenario's 5 frames a second) through `patriot live` with
the hrnet pipeline (the oracle where its weights are missing) into the board, which shows the deck,
the processed rate, the glass-to-board latency and each camera's health (Ctrl-C to stop). The
live poses go to live-poses.jsonl.

Outputs go under --workdir (default runs/demo): render/ (frames, truth, COCO labels),
poses.jsonl (the followed pipeline's tracked poses), report/ (report.md, metrics.json, plots/),
overlays/ (per camera image and contact sheets), board.sqlite3.
A second run reuses render/ when the scenario and renderer settings are unchanged, and replaces
what an earlier demo wrote there otherwise. An existing --workdir that no demo wrote (it holds
neither .patriot-output.json nor render/demo-settings.json) and is not empty is refused before any
work unless --force.

examples:
  patriot demo                 # render, the board following hrnet, the table; http://127.0.0.1:8000/
  patriot demo --no-board      # stop after the table
  patriot demo --all-pipelines # the table of every pipeline (says how long first)
  patriot demo --live          # the live system: the render as 7 live streams into the board
  patriot demo --scale 1.0 --port 8080
  patriot demo --no-board --threads 1   # beside a training job on the same cores
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from patriot.commands.threads import add_threads_argument, apply_threads
from patriot.errors import PatriotError
from patriot.outputs import (
    MARKER,
    OutputDir,
    check_output_file,
    is_patriot_output,
    mark_output_dir,
    prepare_output_dir,
)

if TYPE_CHECKING:
    from patriot.board.client import BoardClient
    from patriot.evaluation.experiment import Variant
    from patriot.records import PosesRecord

HELP = "the main job: render the built-in scenario, track it into the board, print the table"
SCENARIO = "two-aircraft-occlusion"
STAMP = "demo-settings.json"  # in render/: the settings of the render there


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--workdir",
        type=Path,
        default=Path("runs/demo"),
        help="outputs (default runs/demo); one that no demo wrote is refused unless empty or --force",
    )
    parser.add_argument(
        "--force",
        action="store_true",
        help="use an existing --workdir that no demo wrote (its render/, report/, overlays/ are replaced)",
    )
    parser.add_argument(
        "--no-board", action="store_true", help="no board: stop after printing the evaluation table"
    )
    parser.add_argument(
        "--all-pipelines",
        action="store_true",
        help="the table of every pipeline whose weights ship (and the oracle's solvers and noise "
        "levels): tens of minutes on a CPU; the demo measures and prints how long first",
    )
    parser.add_argument(
        "--scale", type=float, default=0.5, help="render resolution scale of the 1920×1080 rig (default 0.5)"
    )
    parser.add_argument("--host", default="127.0.0.1", help="board address (default 127.0.0.1)")
    parser.add_argument("--port", type=int, default=8000, help="board port (default 8000)")
    parser.add_argument("--token", help="board write token (default: $PATRIOT_BOARD_TOKEN, else a new one)")
    parser.add_argument(
        "--pipelines",
        type=lambda text: [p.strip() for p in text.split(",") if p.strip()],
        help="comma-separated pipelines for the table (default: hrnet and the oracle; with "
        "--all-pipelines, every pipeline whose weights ship)",
    )
    parser.add_argument(
        "--live",
        action="store_true",
        help="play the render as 7 live streams through `patriot live` into the board",
    )
    parser.add_argument("--max-seconds", type=float, help="with --live: stop after this many seconds")
    add_threads_argument(parser)


def _inputs_digest() -> str:
    """A digest of what the render depends on: the package's data files and renderer sources."""
    import hashlib

    from patriot.assets import ASSETS_DIR

    digest = hashlib.sha256()
    package = ASSETS_DIR.parent
    for path in sorted([*ASSETS_DIR.rglob("*.json"), *(package / "synth").rglob("*")]):
        if path.is_file() and path.suffix in (".json", ".py", ".glsl", ".vert", ".frag"):
            digest.update(path.relative_to(package).as_posix().encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def prepare_workdir(work: Path, force: bool) -> list[OutputDir]:
    """Check the workdir and everything the demo writes there before any work; mark the workdir.

    Returns the checked report/ and overlays/ directories. The workdir is the demo's when it is
    new or empty, holds the marker, or holds an earlier demo's render/demo-settings.json.
    """
    if work.exists() and not work.is_dir():
        raise PatriotError(f"--workdir {work}: exists and is not a directory")
    earlier = is_patriot_output(work) or (work / "render" / STAMP).is_file()
    if work.is_dir() and any(work.iterdir()) and not earlier and not force:
        raise PatriotError(
            f"--workdir {work}: exists and no demo wrote it (no {MARKER}); choose a new directory, "
            "or pass --force to write render/, report/, overlays/, poses.jsonl and board.sqlite3 there"
        )
    # the demo owns its workdir now: what it writes there replaces the earlier demo's
    prepare_output_dir(work / "render", "render", force=True, flag="--workdir")
    outputs = [
        prepare_output_dir(work / name, "demo", force=True, flag="--workdir")
        for name in ("report", "overlays")
    ]
    for name in ("poses.jsonl", "board.sqlite3"):
        check_output_file(work / name, flag="--workdir")
    mark_output_dir(OutputDir(work.absolute(), "demo"))
    return outputs


def render_once(work: Path, scale: float) -> Path:
    """Render the built-in scenario into work/render unless an identical render is already there."""
    from patriot.io import write_json

    out = work / "render"
    stamp = out / STAMP
    settings = {"scenario": SCENARIO, "scale": scale, "inputs": _inputs_digest()}
    if stamp.exists() and (out / "annotations.json").exists():
        try:
            if json.loads(stamp.read_text()) == settings:
                print(f"demo: reusing the render in {out}")
                return out
        except json.JSONDecodeError:
            pass
    print(f"demo: rendering {SCENARIO} into {out}")
    # In its own process: importing torchvision after an EGL context existed segfaults here
    # (Mesa llvmpipe + torchvision's native libraries), and the pipelines import torchvision.
    command = [
        *(sys.executable, "-m", "patriot", "render", SCENARIO, "--out", str(out), "--scale", str(scale)),
        "--force",  # render/ is the demo's: prepare_workdir checked the workdir
    ]
    if subprocess.run(command).returncode != 0:
        raise PatriotError(f"rendering {SCENARIO} failed (command: {' '.join(command)})")
    write_json(stamp, settings)
    return out


def table_variants(pipelines: list[str], everything: bool) -> tuple[list[Variant], Variant]:
    """The table's rows and the row the board follows. By default the default network pipeline
    (:func:`board_pipeline`) and the oracle at σ = 0.5 px as the geometry's reference; with
    ``everything`` (``--all-pipelines`` or ``--pipelines``) the oracle with both solvers and two
    noise levels (the geometry's limit, and why the default solver is the default) and each network
    pipeline with the default solver."""
    from patriot.choices import DEFAULT_SOLVER
    from patriot.evaluation.experiment import variants

    followed = board_pipeline(pipelines)
    board_row = variants([followed], [DEFAULT_SOLVER], [0.5] if followed == "oracle" else [])[0]
    if not everything:
        reference = [] if followed == "oracle" else variants(["oracle"], [DEFAULT_SOLVER], [0.5])
        return [board_row, *reference], board_row
    networks = [name for name in pipelines if name != "oracle"]
    rows = variants([n for n in pipelines if n == "oracle"], ["deck", "pnp-svd"], [0.5, 1.0])
    rows += variants(networks, [DEFAULT_SOLVER], [])
    return rows, next(row for row in rows if row.label == board_row.label)


def board_pipeline(pipelines: list[str]) -> str:
    """The pipeline the board follows: ``hrnet`` (the default pipeline) when it is among
    ``pipelines``, else their first network pipeline, else the oracle."""
    networks = [name for name in pipelines if name != "oracle"]
    return "hrnet" if "hrnet" in networks else (networks[0] if networks else "oracle")


def estimate_seconds(render_dir: Path, rows: list[Variant]) -> dict[str, float]:
    """Each row's seconds for the whole render, measured here: the second of two time steps of its
    pipeline (the first pays for loading and warming up) × the render's time steps."""
    import time

    from patriot.data.rendered import RenderedDataset
    from patriot.pipelines.registry import build_pipeline
    from patriot.pipelines.runner import default_tracker, process_step

    dataset = RenderedDataset(render_dir)
    first = dataset.frames()[: min(2, len(dataset))]
    per_pipeline: dict[str, float] = {}
    for row in rows:
        if row.pipeline in per_pipeline:
            continue
        pipeline = build_pipeline(row.pipeline, solver=row.solver)
        tracker = default_tracker(pipeline)
        seconds = 0.0
        for frame_set in first:
            started = time.perf_counter()
            process_step(frame_set, dataset.camera_by_name, pipeline, tracker)
            seconds = time.perf_counter() - started
        per_pipeline[row.pipeline] = seconds * len(dataset)
    return {row.label: per_pipeline[row.pipeline] for row in rows}


def run(args: argparse.Namespace) -> int:
    from patriot.data.rendered import RenderedDataset
    from patriot.evaluation.experiment import evaluate_dataset
    from patriot.evaluation.overlays import write_estimate_overlays
    from patriot.evaluation.report import format_ground_table, format_table
    from patriot.io import write_jsonl
    from patriot.pipelines.registry import BUILDERS, shipped_pipelines

    if not 0.05 <= args.scale <= 1.0:
        raise PatriotError(f"--scale {args.scale}: must be between 0.05 and 1")
    pipelines = args.pipelines or shipped_pipelines()
    unknown = [name for name in pipelines if name not in BUILDERS]
    if unknown:
        raise PatriotError(f"--pipelines: unknown pipeline {unknown[0]!r} (available: {', '.join(BUILDERS)})")
    if args.max_seconds is not None and not args.live:
        raise PatriotError("--max-seconds goes with --live")
    if args.live and args.all_pipelines:
        raise PatriotError("--all-pipelines makes the evaluation table: it does not go with --live")
    apply_threads(args.threads)
    work: Path = args.workdir
    report_dir, overlays_dir = prepare_workdir(work, args.force)
    render_dir = render_once(work, args.scale)
    if args.live:
        return run_live_demo(args, render_dir, pipelines)
    everything = args.all_pipelines or bool(args.pipelines)
    rows, followed = table_variants(pipelines, everything)
    if everything:
        seconds = estimate_seconds(render_dir, rows)
        each = ", ".join(f"{label} {s / 60:.1f}" for label, s in seconds.items())
        total_min = sum(seconds.values()) / 60
        print(f"demo: the table tracks the render {len(rows)} times: about {total_min:.0f} min here")
        print(f"demo: minutes per row, from one time step of each: {each}")
    else:
        print("demo: the table of every pipeline is `patriot demo --all-pipelines` (it says how long first)")
    print(f"demo: tracking with {', '.join(row.label for row in rows)}")
    db = work / "board.sqlite3"
    for suffix in ("", "-wal", "-shm"):
        Path(f"{db}{suffix}").unlink(missing_ok=True)
    with contextlib.ExitStack() as stack:
        on_record: Callable[[Variant, PosesRecord], None] | None = None
        if not args.no_board:
            client, _ = stack.enter_context(board_process(args, db))
            client.start_run("patriot demo")
            print(f"demo: the board at {client.url}/ follows {followed.label} as it is tracked")

            def on_record(row: Variant, record: PosesRecord) -> None:
                if row == followed:
                    client.post_poses(record.to_json())

        results, runs, ground = evaluate_dataset(render_dir, report_dir, rows, on_record=on_record)
    print()
    print(format_table(results))
    if any(ground.values()):
        print()
        print(format_ground_table(ground))
    poses_path = work / "poses.jsonl"
    write_jsonl(poses_path, [record.to_json() for record in runs[followed.label].tracked])
    overlays = write_estimate_overlays(RenderedDataset(render_dir), runs[followed.label], overlays_dir)
    print(f"\ndemo: report {work / 'report' / 'report.md'}, tracked poses ({followed.label}) {poses_path}")
    print(f"demo: {overlays} overlays of {followed.label}'s estimates vs the truth in {work / 'overlays'}")
    if args.no_board:
        return 0
    from patriot.commands import board

    board_args = argparse.Namespace(
        db=db,
        host=args.host,
        port=args.port,
        token=args.token or os.environ.get(board.TOKEN_ENV),
        token_file=None,
        keep=None,
        replay=poses_path,
        speed=1.0,
        loop=True,
        stale_after=1.0,
    )
    print("demo: the board replays the tracked poses now (Ctrl-C to stop)")
    return board.run(board_args)


@contextlib.contextmanager
def board_process(args: argparse.Namespace, db: Path) -> Iterator[tuple[BoardClient, str]]:
    """A `patriot board` process on ``db`` at ``--host``/``--port`` for the demo's writes: a client
    and its write token (``--token``, ``$PATRIOT_BOARD_TOKEN`` or a new one, handed to
    the board by its environment: on no command line, where every local user sees it)."""
    import secrets

    from patriot.board.client import BoardClient, wait_for_board
    from patriot.commands import board

    token = args.token or os.environ.get(board.TOKEN_ENV) or secrets.token_urlsafe(16)
    url = f"http://{args.host}:{args.port}"
    command = [sys.executable, "-m", "patriot", "board", "--db", str(db), "--host", args.host]
    command += ["--port", str(args.port)]
    server = subprocess.Popen(command, env={**os.environ, board.TOKEN_ENV: token})
    try:
        wait_for_board(url, server)
        yield BoardClient(url, token), token
    finally:
        server.terminate()
        try:
            server.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.kill()


def run_live_demo(args: argparse.Namespace, render_dir: Path, pipelines: list[str]) -> int:
    """Serve the board and feed it `patriot live` on the render played as live (module doc)."""
    from patriot.commands import live
    from patriot.runtime import DEFAULT_RUNTIME

    pipeline = "hrnet" if "hrnet" in pipelines else "oracle"
    db = args.workdir / "board-live.sqlite3"
    for suffix in ("", "-wal", "-shm"):
        Path(f"{db}{suffix}").unlink(missing_ok=True)
    with board_process(args, db) as (client, token):
        print(f"demo: the board is at {client.url}/ (operator token {token}); live [{pipeline}] on 7 streams")
        # live's own parser, so the demo takes its defaults (an argv parsed in this process:
        # the token is on no command line)
        live_parser = argparse.ArgumentParser(prog="patriot live")
        live.add_arguments(live_parser)
        live_argv = [str(render_dir), "--pipeline", pipeline, "--out", str(args.workdir / "live-poses.jsonl")]
        live_argv += ["--realtime", "--loop", "--board", client.url, "--board-token", token]
        live_argv += ["--runtime", DEFAULT_RUNTIME]
        if args.max_seconds is not None:
            live_argv += ["--max-seconds", str(args.max_seconds)]
        live_args = live_parser.parse_args(live_argv)
        live_args.threads = args.threads
        return live.run(live_args)
