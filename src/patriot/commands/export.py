"""Export a network to ONNX, for ONNX Runtime (the pipelines' ``--runtime onnx``) or any other
ONNX consumer.

MODEL is one of detector, hrnet, encdec, higherhrnet, pifpaf, people: the shipped weights of that network
(src/patriot/weights/MODEL.pt, or $PATRIOT_WEIGHTS) unless --checkpoint names another checkpoint.
The file records in its ONNX metadata (metadata_props) the model name, classes, keypoint set,
input size, batch, input normalisation and the source checkpoint's sha256; the pipelines refuse
a model whose record does not match the checkpoint they were given.

Before anything is written the export is run by ONNX Runtime and compared with the torch network
on real frames: the first time step of --data (a dataset from `patriot render`), or of the
built-in two-aircraft-occlusion scenario rendered at 1920×1080 when --data is not given. Boxes
must agree within 0.5 px, keypoints within 0.05 px; a failed check is an error and no file.

The detector's batch (images per run) is fixed in the graph: the cameras of the check time step,
or --batch N of them.

examples:
  patriot export hrnet --out hrnet.onnx
  patriot export detector --out detector.onnx --data runs/demo/render --batch 7
  patriot export hrnet --checkpoint runs/hrnet.pt --out runs/hrnet.onnx
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from patriot.commands.threads import positive_int
from patriot.models import MODEL_NAMES

HELP = "export a network to ONNX with its metadata, checked against torch on rendered frames"
CHECK_SCENARIO = "two-aircraft-occlusion"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", metavar="MODEL", choices=MODEL_NAMES, help=", ".join(MODEL_NAMES))
    parser.add_argument("--out", type=Path, required=True, metavar="FILE.onnx", help="ONNX file to write")
    parser.add_argument("--checkpoint", type=Path, help="checkpoint to export instead of the shipped weights")
    parser.add_argument(
        "--data", type=Path, help=f"rendered dataset for the check (default: {CHECK_SCENARIO}, rendered)"
    )
    parser.add_argument(
        "--batch", type=positive_int, metavar="N", help="detector: images per run (default: the cameras)"
    )


def run(args: argparse.Namespace) -> int:
    from patriot.data.rendered import RenderedDataset
    from patriot.models.checkpoint import load_checkpoint
    from patriot.pipelines.runner import load_images
    from patriot.pipelines.weights import weights_dir
    from patriot.runtime.export import check_inputs, export_network

    checkpoint = args.checkpoint or weights_dir() / f"{args.model}.pt"
    saved = load_checkpoint(checkpoint, args.model)
    with tempfile.TemporaryDirectory(prefix="patriot-export-") as scratch:
        data = args.data or _render_check_frame(Path(scratch) / "render")
        frame_set = RenderedDataset(data).frames()[0]
        images = load_images(frame_set.image_paths)
        if args.batch is not None:
            images = {name: images[name] for name in sorted(images)[: args.batch]}
        boxes = [
            (k.camera, k.bbox[:2].tolist() + (k.bbox[:2] + k.bbox[2:]).tolist())
            for k in frame_set.keypoints
            if k.camera in images and k.bbox[2] > 4 and k.bbox[3] > 4
        ]
        inputs, box_scale = check_inputs(args.model, saved.model_config(), images, boxes)
        result = export_network(args.model, checkpoint, args.out, inputs, box_scale=box_scale)
    errors = [
        f"{label} {value:.2g}{unit}"
        for label, value, unit in (
            ("boxes", result.box_error_px, " px"),
            ("keypoints", result.keypoint_error_px, " px"),
            ("outputs", result.relative_error, " of range"),
        )
        if value == value  # not nan
    ]
    print(
        f"wrote {result.path} ({args.model}, checked on {len(inputs)} images against torch: "
        f"{', '.join(errors)} apart)"
    )
    return 0


def _render_check_frame(out: Path) -> Path:
    from patriot.synth.dataset import RenderOptions, render_scenario
    from patriot.synth.scenario import load_scenario

    render_scenario(load_scenario(CHECK_SCENARIO), out, RenderOptions(max_frames=1, progress=False))
    return out
