"""Run a pipeline on a rendered dataset and write fused, tracked deck poses.

INPUT is a dataset directory as written by `patriot render` / `patriot synth` (cameras.json,
frames/, truth.jsonl, annotations.json), or video files, one per camera and frame-synchronised,
each named after its camera in --cameras (pano_1.mp4, fixed_fwd.avi, ...; any format OpenCV
decodes). Each time step's camera frames go through the pipeline
(keypoints → pose solver per camera → fusion across cameras → each aircraft's pose refined on its
outline in every image that sees it → deck tracker); the output is a SPEC
poses file with one line per time step (camera null) holding every tracked asset, track id, state
(tentative / confirmed / coasting) and whether the pose is predicted through an occlusion.
With --board, each record is also posted to a running `patriot board`, and the operators'
corrections made there (place, move, remove, merge, undo) come back to the tracker as it goes.
Stage timings go to OUT with the suffix .timings.json ("frames"; with each frame's work counts in
"counts", e.g. the outline's fits and the aircraft its budget left unrefined). Both files are
checked before the run (not a directory, not an input, a place they can be written) and written
atomically; existing files of those names are replaced.

examples:
  patriot track runs/demo/render --pipeline oracle --out runs/poses.jsonl
  patriot track videos/pano_*.mp4 --cameras cameras.json --pipeline hrnet --out poses.jsonl
  patriot track runs/demo/render --pipeline hrnet --no-outline --out poses-keypoints-only.jsonl
  patriot track runs/demo/render --pipeline hrnet --runtime torch --out poses-torch.jsonl
  patriot track runs/demo/render --pipeline hrnet --ground-tiles 3x3 --out poses-tiled.jsonl
  patriot track DIR --pipeline oracle --noise-px 1.0 --solver pnp-svd --out poses.jsonl
  patriot track DIR --pipeline oracle --out poses.jsonl --board http://127.0.0.1:8000 --board-token-file ~/.board-token
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from patriot.choices import SOLVERS
from patriot.commands.board_feed import add_board_token_arguments, board_token
from patriot.commands.grouping import add_grouping_argument
from patriot.commands.people_option import add_people_checkpoint_argument, check_people_checkpoint
from patriot.commands.runtime_option import add_runtime_argument
from patriot.commands.threads import add_threads_argument, apply_threads
from patriot.data.rendered import RenderedDataset
from patriot.data.video import VideoSource
from patriot.errors import PatriotError
from patriot.geometry.camera import load_cameras
from patriot.io import write_json, write_jsonl
from patriot.outputs import check_output_file
from patriot.pipelines.ground_tiles import tile_layout
from patriot.pipelines.registry import BUILDERS, build_pipeline

HELP = "run a pipeline on camera frames: fused, tracked deck poses per frame"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "input", type=Path, nargs="+", help="a dataset directory, or video files named after their cameras"
    )
    parser.add_argument("--pipeline", default="oracle", choices=sorted(BUILDERS), help="default: oracle")
    parser.add_argument(
        "--cameras",
        type=Path,
        help="camera file to use instead of INPUT/cameras.json (e.g. a calibrated one)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        help="poses file to write (JSON lines; replaced if it exists), timings beside it",
    )
    parser.add_argument("--solver", choices=SOLVERS, help="pose solver (default: deck)")
    parser.add_argument(
        "--noise-px", type=float, default=0.5, help="oracle keypoint noise σ in px (default 0.5)"
    )
    parser.add_argument("--seed", type=int, default=0, help="seed for the oracle's noise (default 0)")
    parser.add_argument(
        "--checkpoint", type=Path, help="network checkpoint (hrnet/encdec) instead of the shipped weights"
    )
    parser.add_argument(
        "--detector-checkpoint", type=Path, help="detector checkpoint instead of the shipped weights"
    )
    add_people_checkpoint_argument(parser)
    parser.add_argument(
        "--no-outline",
        action="store_true",
        help="keep the solver's poses: no refinement of each aircraft on its outline in the images",
    )
    parser.add_argument(
        "--ground-tiles",
        metavar="CxR",
        help="hrnet: also search C×R overlapping tiles of each frame for people and tractors, e.g. 3x3 "
        "(each tile at the detector's input size: C·R more detector passes a frame; default: off)",
    )
    add_grouping_argument(parser)
    add_runtime_argument(parser)
    parser.add_argument(
        "--board", metavar="URL", help="also post each tracked frame to a running `patriot board`"
    )
    add_board_token_arguments(parser)
    add_threads_argument(parser)


def _labelled_dataset(args: argparse.Namespace) -> RenderedDataset:
    """The dataset directory, with --cameras (e.g. a calibrated file) replacing its cameras.json."""
    dataset = RenderedDataset(args.input[0])
    if args.cameras is not None:
        cameras = load_cameras(args.cameras)
        missing = set(dataset.camera_by_name) - {c.name for c in cameras}
        if missing:
            raise PatriotError(
                f"{args.cameras}: no camera named {sorted(missing)[0]!r} (used by {args.input[0]})"
            )
        dataset.camera_by_name = {c.name: c for c in cameras}
    return dataset


def timings_path(out: Path) -> Path:
    """Where the stage timings of poses file ``out`` go: ``poses.jsonl`` → ``poses.timings.json``."""
    return out.with_suffix(".timings.json")


def check_inputs_and_outputs(args: argparse.Namespace) -> None:
    """Before any work: every INPUT exists, and --out and its timings file can be written."""
    for path in args.input:
        if not path.exists():
            raise PatriotError(f"{path}: no such file or directory")
    if args.cameras is not None and not args.cameras.exists():
        raise PatriotError(f"--cameras {args.cameras}: no such file")
    inputs: list[Path] = [*args.input, *([args.cameras] if args.cameras else [])]
    for path in args.input:
        if path.is_dir():
            inputs += [path / name for name in ("cameras.json", "truth.jsonl", "annotations.json")]
    check_output_file(args.out, inputs=inputs)
    timings = timings_path(args.out)
    if os.path.abspath(timings) == os.path.abspath(args.out):
        raise PatriotError(f"--out {args.out}: is its own timings file; name it e.g. poses.jsonl")
    check_output_file(timings, inputs=inputs, flag="--out (timings)")


def run(args: argparse.Namespace) -> int:
    from patriot.pipelines.runner import default_tracker, run_pipeline

    apply_threads(args.threads)
    tile_layout(args.ground_tiles)  # a malformed --ground-tiles is named before the inputs are read
    check_inputs_and_outputs(args)
    check_people_checkpoint(args.people_checkpoint, [args.pipeline])
    token = board_token(args) if args.board else None
    if len(args.input) == 1 and args.input[0].is_dir():
        dataset = _labelled_dataset(args)
    else:
        if args.cameras is None:
            raise PatriotError("video input needs --cameras cameras.json (which camera took each video)")
        if args.pipeline == "oracle":
            raise PatriotError("the oracle pipeline reads labels: give it a dataset directory, not videos")
        dataset = VideoSource(args.input, load_cameras(args.cameras))
    pipeline = build_pipeline(
        args.pipeline,
        solver=args.solver,
        noise_px=args.noise_px,
        seed=args.seed,
        checkpoint=args.checkpoint,
        detector_checkpoint=args.detector_checkpoint,
        people_checkpoint=args.people_checkpoint,
        outline=not args.no_outline,
        grouping=args.grouping,
        runtime=args.runtime,
        ground_tiles=args.ground_tiles,
    )
    tracker = default_tracker(pipeline)
    on_record = None
    if args.board:
        from patriot.board.client import BoardClient, CorrectionFeed

        client = BoardClient(args.board, token)
        run_id = client.start_run("patriot track")
        print(f"track: posting to the board at {args.board} as run {run_id}", file=sys.stderr)
        feed = CorrectionFeed(client, tracker, "track")
        on_record = lambda record: feed.post(record.to_json())  # noqa: E731
    result = run_pipeline(dataset, pipeline, tracker=tracker, on_record=on_record)
    write_jsonl(args.out, [record.to_json() for record in result.tracked])
    timings = timings_path(args.out)
    write_json(timings, {"pipeline": pipeline.name, "frames": result.timings, "counts": result.counts})
    print(f"wrote {args.out} ({len(result.tracked)} frames) and {timings}")
    return 0
