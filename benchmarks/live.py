"""Benchmark of the live system: `patriot live` on the 7 cameras of a rendered clip played as live
streams (at the clip's own frame rate, 5 fps for the built-in scenario) into a real `patriot board`,
beside the offline `patriot track` of the same clip.

It starts a board on a free loopback port, runs `patriot live DIR --realtime` for the clip's length
(or ``--seconds``), then `patriot track DIR` (or reads ``--offline POSES``), and reports:
- the processed rate (time steps a second) and the record latency (capture → record made);
- the glass-to-board latency: capture → the board's receive stamp of each record (its event log);
- the in-spec share (SPEC 5: within 1 m and 0.5°) of the aircraft in the processed steps, live and
  offline on the same frames, and offline on every frame;
against the targets (p95 glass-to-board ≤ 1.5 s, ≥ 1 processed step a second, in spec within
2 points of offline). Prints JSON and writes it atomically to ``--out``. Not run in CI (minutes).

    .venv/bin/python benchmarks/live.py --data runs/demo/render --pipeline hrnet
    .venv/bin/python benchmarks/live.py --data runs/demo/render --pipeline pifpaf \\
        --checkpoint src/patriot/weights/pifpaf_shufflenet.pt --out benchmarks/results/live_pifpaf_shufflenet.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import secrets
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from patriot.board.client import wait_for_board
from patriot.board.store import EventStore
from patriot.commands.live import DEFAULT_DETECTOR_CAMERAS
from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from patriot.evaluation.experiment import aircraft_truth
from patriot.evaluation.pose_metrics import evaluate_poses
from patriot.io import read_jsonl, write_json
from patriot.records import PosesRecord
from patriot.runtime import DEFAULT_RUNTIME, RUNTIMES

TARGETS = {"glass_to_board_p95_s": 1.5, "processed_hz": 1.0, "in_spec_gap_points": 2.0}


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _patriot(*args: str) -> list[str]:
    return [sys.executable, "-m", "patriot", *args]


def _start_board(db: Path, port: int, token: str) -> subprocess.Popen:
    board = subprocess.Popen(
        _patriot("board", "--db", str(db), "--port", str(port)),
        env={**os.environ, "PATRIOT_BOARD_TOKEN": token},
        stdout=subprocess.DEVNULL,
    )
    try:
        wait_for_board(f"http://127.0.0.1:{port}", board)
    except PatriotError:
        board.kill()
        raise
    return board


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _in_spec_pct(truth: list[PosesRecord], records: list[PosesRecord]) -> float:
    return evaluate_poses(truth, records).overall.in_spec_pct


def _percentiles(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"p50": None, "p95": None, "max": None}
    return {
        "p50": round(float(np.percentile(values, 50)), 4),
        "p95": round(float(np.percentile(values, 95)), 4),
        "max": round(float(np.max(values)), 4),
    }


def run(args: argparse.Namespace) -> dict[str, object]:
    dataset = RenderedDataset(args.data)
    truth = aircraft_truth(dataset)
    duration = max(r.t for r in truth) if args.seconds is None else args.seconds
    work = args.workdir or Path(tempfile.mkdtemp(prefix="patriot-live-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    token = secrets.token_urlsafe(12)
    port = _free_port()
    board = _start_board(work / "board.sqlite3", port, token)
    try:
        live_out = work / "live.jsonl"
        command = _patriot("live", str(args.data), "--realtime", "--pipeline", args.pipeline)
        command += ["--out", str(live_out), "--max-seconds", str(duration), "--threads", str(args.threads)]
        command += ["--board", f"http://127.0.0.1:{port}", "--runtime", args.runtime]
        if args.pipeline == "hrnet":
            command += ["--detector-cameras", str(args.detector_cameras)]
        if args.checkpoint is not None:
            command += ["--checkpoint", str(args.checkpoint)]
        if args.refine_track_crops:
            command += ["--refine-track-crops"]
        if args.no_flip_test:
            command += ["--no-flip-test"]
        if args.no_people_detector:
            command += ["--no-people-detector"]
        load_before = os.getloadavg()[0]
        subprocess.run(command, check=True, env={**os.environ, "PATRIOT_BOARD_TOKEN": token})
    finally:
        board.terminate()
        board.wait(timeout=30)
    load_after = os.getloadavg()[0]
    records = read_jsonl(live_out)
    steps = [r for r in records if r.get("capture_t") is not None]
    store = EventStore(work / "board.sqlite3")
    try:
        rows = [(event.payload, event.wall) for event in store.events() if event.kind == "poses"]
    finally:
        store.close()
    glass = [wall - p["capture_t"] for p, wall in rows if p.get("capture_t") is not None]
    summary = json.loads(live_out.with_suffix(".summary.json").read_text())

    if args.offline is None:
        offline_out = work / "offline.jsonl"
        command = _patriot("track", str(args.data), "--pipeline", args.pipeline, "--out", str(offline_out))
        command += ["--runtime", args.runtime]
        if args.checkpoint is not None:
            command += ["--checkpoint", str(args.checkpoint)]
        subprocess.run([*command, "--threads", str(args.threads)], check=True)
    else:
        offline_out = args.offline
    offline = [PosesRecord.from_json(r) for r in read_jsonl(offline_out)]
    processed = {r["frame"] for r in steps}
    truth_processed = [r for r in truth if r.frame in processed]
    live_in_spec = _in_spec_pct(truth_processed, [PosesRecord.from_json(r) for r in steps])
    offline_same = _in_spec_pct(truth_processed, [r for r in offline if r.frame in processed])
    offline_all = _in_spec_pct(truth, offline)
    camera = dataset.cameras[0]
    result: dict[str, object] = {
        "data": str(args.data),
        "offline": "patriot track (this run)" if args.offline is None else str(args.offline),
        "pipeline": args.pipeline,
        "checkpoint": None if args.checkpoint is None else args.checkpoint.name,
        "runtime": args.runtime,
        "cameras": len(dataset.cameras),
        "resolution": f"{camera.width}x{camera.height}",
        "clip_fps": round(len(truth) / (duration + 1e-9), 2) if args.seconds is None else None,
        "seconds": summary["seconds"],
        "threads": args.threads,
        "machine": {
            "cpu": _cpu_model(),
            "cores": os.cpu_count(),
            "load_average_1min_before": round(load_before, 2),
            "load_average_1min_after": round(load_after, 2),
        },
        "detector_cameras": args.detector_cameras if args.pipeline == "hrnet" else None,
        "refine_track_crops": args.refine_track_crops,
        "flip_test": not args.no_flip_test,
        "people_detector": not args.no_people_detector,
        "steps": len(steps),
        "processed_hz": summary["processed_hz"],
        "record_latency_s": _percentiles([r["latency_s"] for r in steps]),
        "glass_to_board_s": _percentiles(glass),
        "dropped_frames": {name: c["dropped"] for name, c in summary["cameras"].items()},
        "in_spec_pct": {
            "live_processed_steps": round(live_in_spec, 2),
            "offline_same_frames": round(offline_same, 2),
            "offline_all_frames": round(offline_all, 2),
        },
        "targets": TARGETS,
    }
    p95 = result["glass_to_board_s"]["p95"]
    result["meets"] = {
        "glass_to_board_p95": p95 is not None and p95 <= TARGETS["glass_to_board_p95_s"],
        "processed_hz": summary["processed_hz"] >= TARGETS["processed_hz"],
        "in_spec_gap": abs(live_in_spec - offline_same) <= TARGETS["in_spec_gap_points"],
    }
    return result


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--data", type=Path, default=Path("runs/demo/render"), help="a rendered clip")
    parser.add_argument("--pipeline", default="hrnet", help="default hrnet")
    parser.add_argument(
        "--checkpoint", type=Path, help="the pipeline's network weights instead of its shipped file"
    )
    parser.add_argument("--seconds", type=float, help="how long to run live (default: the clip's length)")
    parser.add_argument(
        "--offline", type=Path, help="an offline poses file of the clip instead of running track"
    )
    parser.add_argument(
        "--workdir",
        type=Path,
        help="keep the board's log and the live and offline poses here (default: a temp dir)",
    )
    parser.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    parser.add_argument(
        "--runtime", choices=RUNTIMES, default=DEFAULT_RUNTIME, help=f"default {DEFAULT_RUNTIME}"
    )
    parser.add_argument(
        "--detector-cameras",
        type=int,
        default=DEFAULT_DETECTOR_CAMERAS,
        help=f"hrnet: patriot live --detector-cameras (default {DEFAULT_DETECTOR_CAMERAS}; 0: every camera)",
    )
    parser.add_argument(
        "--refine-track-crops", action="store_true", help="hrnet: patriot live --refine-track-crops"
    )
    parser.add_argument("--no-flip-test", action="store_true", help="hrnet: patriot live --no-flip-test")
    parser.add_argument(
        "--no-people-detector", action="store_true", help="hrnet: patriot live --no-people-detector"
    )
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/live.json"))
    args = parser.parse_args(argv)
    try:
        result = run(args)
    except (PatriotError, subprocess.CalledProcessError) as error:
        print(f"benchmarks/live.py: {error}", file=sys.stderr)
        return 2
    print(json.dumps(result, indent=2))
    write_json(args.out, result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
