"""Run a pipeline live on the cameras' streams: the newest time step, always; the board kept current.

SOURCE is one of
  - a sources file, JSON {"sources": {"pano_1": "rtsp://10.0.0.21/stream1", ...}} naming each
    camera's stream: RTSP (H.264/H.265), HTTP MJPEG, a V4L2 device (/dev/video0), or a video file;
  - a rendered dataset directory (as `patriot render` writes), played as if live;
  - a folder of per-camera videos named after their cameras (pano_1.mp4, ...), played as if live.
Every camera of --cameras needs a source, and every source's frames the size of its camera; a
missing source, a wrong URL or a size mismatch is a one-line error before anything runs.

One reader per camera keeps only that camera's newest frame. A time step is made from the
cameras' newest frames whose capture times lie within --sync-tolerance of each other; a camera
with no frame for --stale-after seconds is stale (left out, shown on the board, its aircraft
coasting in the tracker) and its reader reconnects with back-off until the stream returns. The
pipeline always takes the newest complete step and drops what it cannot keep up with, so the
latency does not grow. Each record goes to --out as it is made (OUT.partial until the run ends,
then renamed) and, with --board, to a running `patriot board`; every record carries capture_t,
latency_s, processed_hz and the cameras' health, and the cameras' health also goes to the board
four times a second whatever the pipeline is doing; the operators' corrections made on the board
(place, move, remove, merge, undo) come back to the tracker as it goes. The poses file and its .summary.json are checked
before the run (not a directory, not an input, a place they can be written); existing files of
those names are replaced. Ctrl-C, SIGTERM or --max-seconds end the run with
the poses file complete. A summary (processed rate, latency percentiles, dropped frames) goes to
OUT with the suffix .summary.json.

With --realtime, a dataset or video folder is released frame by frame at its own frame rate, as
cameras would; without it, as fast as the pipeline takes the frames (nothing dropped; for tests).

examples:
  patriot live cams.sources.json --cameras cameras.json --pipeline hrnet --out poses.jsonl \\
      --board http://127.0.0.1:8000 --board-token-file ~/.board-token
  patriot live runs/demo/render --realtime --pipeline hrnet --out runs/live.jsonl --max-seconds 60
  patriot live runs/demo/render --realtime --loop --pipeline oracle --out runs/live.jsonl
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING

from patriot.commands.board_feed import add_board_token_arguments, board_token
from patriot.commands.runtime_option import add_runtime_argument
from patriot.commands.threads import add_threads_argument, apply_threads
from patriot.errors import PatriotError
from patriot.outputs import check_output_file
from patriot.pipelines.registry import BUILDERS

if TYPE_CHECKING:
    from patriot.pipelines.base import Pipeline

# Cameras the hrnet detector searches per live time step (--detector-cameras), with the crops at
# the tracks' predictions not refined again, chosen on the validation clip
# benchmarks/scenarios/live_validation.json (benchmarks/results/live_validation.json).
DEFAULT_DETECTOR_CAMERAS = 2
HELP = "run a pipeline live on camera streams (or a recording played as live) into the board"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "source", type=Path, help="a sources file (JSON), a rendered dataset DIR or a video folder"
    )
    parser.add_argument(
        "--cameras", type=Path, help="camera file (default: SOURCE/cameras.json for a dataset directory)"
    )
    parser.add_argument("--pipeline", default="hrnet", choices=sorted(BUILDERS), help="default: hrnet")
    parser.add_argument(
        "--checkpoint",
        type=Path,
        metavar="CKPT",
        help="the pipeline's network weights instead of its shipped file (e.g. "
        "src/patriot/weights/pifpaf_shufflenet.pt: pifpaf on a ShuffleNetV2)",
    )
    parser.add_argument("--out", type=Path, required=True, help="poses file to write (JSON lines)")
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="play a dataset or video folder at its own frame rate, as live",
    )
    parser.add_argument("--loop", action="store_true", help="replay a dataset or video folder from the start")
    parser.add_argument("--max-seconds", type=float, help="end the run after this many seconds")
    parser.add_argument(
        "--sync-tolerance",
        type=float,
        default=0.25,
        metavar="S",
        help="how far apart [s] one time step's capture times may be (default 0.25: a little over a "
        "5 fps frame period, as unsynchronised cameras' newest frames lie up to one period apart)",
    )
    parser.add_argument(
        "--stale-after",
        type=float,
        default=1.0,
        metavar="S",
        help="a camera with no frame for this long [s] is stale (default 1)",
    )
    parser.add_argument(
        "--no-outline", action="store_true", help="no outline refinement (faster, less exact)"
    )
    parser.add_argument(
        "--outline-budget",
        type=float,
        default=0.5,
        metavar="S",
        help="wall seconds a step's outline refinement may start searches in (default 0.5): on a crowded "
        "deck the aircraft beyond it keep their solver poses rather than stall the loop",
    )
    parser.add_argument(
        "--detector-cameras",
        type=int,
        default=DEFAULT_DETECTOR_CAMERAS,
        metavar="K",
        help=f"hrnet: run the detector on K cameras a time step, in turn, and crop the others where "
        f"the tracker expects its aircraft (default {DEFAULT_DETECTOR_CAMERAS}; every camera is "
        "searched for new aircraft every ceil(cameras / K) steps; 0: every camera every step)",
    )
    parser.add_argument(
        "--refine-track-crops",
        action="store_true",
        help="hrnet: a second keypoint pass on the crops at the tracks' predictions too (off by "
        "default: their box is the projected model's already, and the pass costs one keypoint "
        "network run per tracked aircraft and camera)",
    )
    parser.add_argument(
        "--no-flip-test",
        action="store_true",
        help="hrnet: no keypoint pass on the mirrored crops (halves the keypoint network's time; "
        "the estimate is the crop's alone)",
    )
    parser.add_argument(
        "--no-people-detector",
        action="store_true",
        help="hrnet, encdec: take the crew's boxes from the aircraft detector rather than the people "
        "detector (people.pt): one network less a step, but the aircraft detector finds few people",
    )
    parser.add_argument(
        "--noise-px", type=float, default=0.5, help="oracle keypoint noise σ in px (default 0.5)"
    )
    parser.add_argument("--board", metavar="URL", help="also post each record to a running `patriot board`")
    add_board_token_arguments(parser)
    add_runtime_argument(parser)
    add_threads_argument(parser)


def live_pipeline(args: argparse.Namespace) -> Pipeline:
    """The pipeline ``args`` ask for, with the live loop's settings."""
    from patriot.pipelines.outline import OutlineConfig
    from patriot.pipelines.registry import build_pipeline

    outline = False if args.no_outline else OutlineConfig(budget_s=args.outline_budget)
    options: dict[str, object] = {} if args.pipeline == "oracle" else {"runtime": args.runtime}
    if args.checkpoint is not None:
        options["checkpoint"] = args.checkpoint
    if args.pipeline == "hrnet":
        # one pipeline sees these frames: no detections to share, no image hashing on the hot path
        options.update(
            share_detections=False,
            detector_cameras=args.detector_cameras or None,
            refine_track_crops=args.refine_track_crops,
            flip_test=not args.no_flip_test,
        )
    if args.pipeline in ("hrnet", "encdec") and args.no_people_detector:
        options["people_detector"] = False
    return build_pipeline(args.pipeline, noise_px=args.noise_px, outline=outline, **options)


def _check_options(args: argparse.Namespace) -> None:
    if args.max_seconds is not None and not args.max_seconds > 0:
        raise PatriotError(f"--max-seconds {args.max_seconds}: must be positive")
    if not 0 <= args.sync_tolerance <= 5:
        raise PatriotError(f"--sync-tolerance {args.sync_tolerance}: must be between 0 and 5 s")
    if not 0 <= args.outline_budget <= 60:
        raise PatriotError(f"--outline-budget {args.outline_budget}: must be between 0 and 60 s")
    if args.detector_cameras < 0:
        raise PatriotError(f"--detector-cameras {args.detector_cameras}: must be 0 (every camera) or more")
    if not 0 < args.stale_after <= 60:
        raise PatriotError(f"--stale-after {args.stale_after}: must be between 0 and 60 s")
    if not args.source.exists():
        raise PatriotError(f"{args.source}: no such sources file, dataset or video folder")
    if args.checkpoint is not None:
        if args.pipeline == "oracle":
            raise PatriotError("--checkpoint: the oracle pipeline reads labels and has no network")
        if not args.checkpoint.is_file():
            raise PatriotError(f"--checkpoint {args.checkpoint}: no such file")
    inputs = [args.source, args.cameras]
    check_output_file(args.out, inputs=inputs)
    check_output_file(args.out.with_suffix(".summary.json"), inputs=inputs, flag="--out (summary)")
    if args.board:
        board_token(args)


def _camera_file(args: argparse.Namespace) -> Path:
    if args.cameras is not None:
        if not args.cameras.is_file():
            raise PatriotError(f"--cameras {args.cameras}: no such camera file")
        return args.cameras
    if args.source.is_dir() and (args.source / "cameras.json").is_file():
        return args.source / "cameras.json"
    raise PatriotError(f"{args.source}: give the camera file with --cameras")


def run(args: argparse.Namespace) -> int:
    from patriot.data.rendered import RenderedDataset
    from patriot.geometry.camera import load_cameras
    from patriot.io import write_json
    from patriot.live.camera_health import CameraWatch
    from patriot.live.loop import LabelledFrames, LiveOptions, RateMeter, run_live
    from patriot.live.playback import PlaybackReader
    from patriot.live.poses_file import LivePosesFile
    from patriot.live.sources import open_readers
    from patriot.live.steps import StepAssembler
    from patriot.pipelines.runner import default_tracker

    _check_options(args)
    apply_threads(args.threads)
    cameras = load_cameras(_camera_file(args))
    labels = None
    if args.pipeline == "oracle":
        if not (args.source.is_dir() and (args.source / "annotations.json").is_file()):
            raise PatriotError("the oracle pipeline reads labels: give it a rendered dataset directory")
        labels = LabelledFrames(RenderedDataset(args.source))
    feed = None
    if args.board:
        from patriot.live.board_feed import BoardFeed

        feed = BoardFeed(args.board, board_token(args))
        print(f"live: posting to the board at {args.board} as run {feed.run}", file=sys.stderr)
    pipeline = live_pipeline(args)
    tracker = default_tracker(pipeline)
    readers = open_readers(args.source, cameras, realtime=args.realtime, loop=args.loop)
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda *_: stop.set()) for sig in (signal.SIGINT, signal.SIGTERM)}
    out = LivePosesFile(args.out)
    print(
        f"live [{pipeline.name}]: {len(readers)} cameras from {args.source}; Ctrl-C to stop; "
        f"writing {out.partial} (renamed to {args.out} at the end)",
        file=sys.stderr,
    )

    def on_record(record) -> None:
        data = record.to_json()
        out.write(data)
        if feed is not None:
            # the record as made: with the operators' corrections the tracker had taken so far;
            # those the board has sent back since go into the tracker before the next step
            feed.post(data)
            feed.apply_corrections(tracker, record.record.t)
        if record.capture_t is not None and out.lines % 10 == 1:
            print(
                f"live: frame {record.record.frame}, {record.processed_hz:.2f} steps/s, "
                f"latency {record.latency_s:.2f} s, stale cameras: "
                f"{', '.join(c.name for c in record.cameras if c.stale) or 'none'}",
                file=sys.stderr,
            )

    def ended() -> bool:
        return all(reader.status().ended for reader in readers.values())

    try:
        from patriot.live.warmup import first_images, warm_up

        seconds = warm_up(pipeline, {c.name: c for c in cameras}, first_images(readers), labels)
        print(f"live: pipeline warmed up on the first frames ({seconds:.1f} s)", file=sys.stderr)
        for reader in readers.values():
            if not reader.started:
                reader.start()
        assembler = StepAssembler(
            readers, tolerance_s=args.sync_tolerance, stale_after_s=args.stale_after, clock=time.time
        )
        options = LiveOptions(max_seconds=args.max_seconds)
        meter = RateMeter(options.rate_window_s)
        if feed is not None:
            # the cameras' health on its own schedule: a long step does not delay a stale camera
            feed.watch_cameras(CameraWatch(assembler, meter.rate, readers))
        summary = run_live(
            assembler,
            {c.name: c for c in cameras},
            pipeline,
            tracker,
            on_record=on_record,
            stop=stop,
            sources_ended=ended,
            labels=labels,
            source_frames=all(isinstance(reader, PlaybackReader) for reader in readers.values()),
            options=options,
            meter=meter,
        )
    except BaseException:
        partial = out.abandon()
        print(f"patriot live: the records so far are in {partial}", file=sys.stderr)
        raise
    finally:
        for reader in readers.values():
            reader.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if feed is not None:
            feed.close()
    path = out.finish()
    statuses = {name: reader.status() for name, reader in readers.items()}
    report = {
        "pipeline": pipeline.name,
        "reason": summary.reason,
        "seconds": round(summary.seconds, 3),
        "steps": summary.steps,
        "heartbeats": summary.heartbeats,
        "processed_hz": round(summary.processed_hz, 3),
        "latency_s": {
            "p50": summary.latency_percentile(50),
            "p95": summary.latency_percentile(95),
            "max": max(summary.latencies_s, default=None),
        },
        "late_frames": summary.late_frames,
        "board_failures": 0 if feed is None else feed.failures,
        "board_dropped": 0 if feed is None else feed.dropped,
        "board_health_messages": 0 if feed is None else feed.health_sent,
        "board_health_failures": 0 if feed is None else feed.health_failures,
        "cameras": {
            name: {"frames": s.frames, "dropped": s.dropped, "reconnects": s.reconnects, "error": s.error}
            for name, s in statuses.items()
        },
    }
    summary_path = args.out.with_suffix(".summary.json")
    write_json(summary_path, report)
    p95 = report["latency_s"]["p95"]
    print(
        f"wrote {path} ({out.lines} records: {summary.steps} steps, {summary.processed_hz:.2f} steps/s"
        + (f", p95 latency {p95:.2f} s" if p95 is not None else "")
        + f"; ended: {summary.reason}) and {summary_path}"
    )
    return 0
