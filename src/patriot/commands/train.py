"""Train one model of the top-down pipelines from a SPEC 3 dataset directory.

MODEL is one of:
  detector  Faster R-CNN MobileNetV3-FPN: boxes + classes (each aircraft type, person, tractor, ...:
            the dataset's categories). Validation: COCO box mAP.
  hrnet     HRNet-W18-small-v2 top-down keypoint heatmaps on box crops. Validation: COCO keypoint
            OKS AP with the keypoint file's sigmas, and keypoint pixel errors (DARK decoding).
  encdec    encoder-decoder yaw bins + offset on square box crops. Validation: yaw error vs truth.
  higherhrnet  bottom-up HigherHRNet on whole frames: heatmaps at strides 4 and 2 + associative-
            embedding tags. Validation: OKS AP and keypoint pixel errors of the decoded aircraft.
  pifpaf    bottom-up composite fields (CIF + CAF) on whole frames, on a ShuffleNetV2 or (--backbone,
            --init-backbone) the top-down HRNet. Validation: as
            higherhrnet. For both, --input-size is the frame width (height: 16:9, to a multiple of 32).
  people    centre-point people detector (stride-4 heatmap + box size) on whole frames at
            --input-size px wide (default 960), trained on --crop windows (default 256);
            --classes person,tractor,... adds a heatmap channel per vehicle class (one pass, the
            box head shared). Validation: COCO box AP of each class, recall / false boxes / F1
            over a score ladder; each class's best-F1 score becomes its score threshold. Several
            --data (and --val) directories are read as one set.
hrnet, higherhrnet, pifpaf and people read several --data directories as one set (each batch drawn
from all of them: e.g. synthetic and real images mixed); --val is one directory but for people.

Input: --data DIR (and optionally --val DIR) as written by `patriot synth` / `patriot render`:
DIR/annotations.json (COCO keypoints), DIR/frames/..., DIR/cameras.json. Output: the checkpoint
CKPT (weights + model config + keypoint set + classes + data + this command + metrics), written
atomically every --checkpoint-every steps, every --checkpoint-minutes and at each epoch's end, and
CKPT.log.jsonl (loss per --log-every steps, validation per epoch). Ctrl-C or SIGTERM stops after
the current step with a checkpoint and exit status 75; the same command with --resume continues
exactly (model, optimizer, scheduler, RNG, data order, step). The device is picked automatically (cuda if present).

examples:
  patriot train hrnet --data runs/synth/train --val runs/synth/val --out runs/hrnet.pt
  patriot train detector --data DIR --out det.pt --epochs 12 --batch-size 4 --resume
  patriot train encdec --data DIR --out encdec.pt --export src/patriot/weights/encdec.pt
See references/README.md for the recipes that made the shipped weights.
"""

from __future__ import annotations

import argparse
import shlex
from pathlib import Path

from patriot.choices import CONFIDENCE_LOSS_NAMES, HEATMAP_LOSS_NAMES, PUSH_LOSSES
from patriot.commands.threads import add_threads_argument, apply_threads
from patriot.errors import PatriotError
from patriot.outputs import check_output_file

HELP = "train the detector, HRNet, the encoder-decoder or a bottom-up model; checkpoints + resume"

STOPPED = 75  # exit status when stopped early by a signal (EX_TEMPFAIL): rerun with --resume

# per-model defaults: (epochs, batch size, learning rate, crop/input size)
DEFAULTS = {
    "detector": (12, 4, 3e-4, None),
    "hrnet": (30, 16, 1e-3, 256),
    "encdec": (30, 32, 1e-3, 128),
    "higherhrnet": (40, 4, 1e-3, 640),
    "pifpaf": (40, 8, 1e-3, 640),
    "people": (30, 16, 2e-3, 960),
}
PEOPLE_CROP = 256  # default training window of the people detector (px)
PEOPLE_EXTRA_CLASSES = ("tractor", "fuel_truck", "spotting_dolly")  # classes the people detector may add
BOTTOM_UP = ("higherhrnet", "pifpaf")
MULTI_DATA = ("hrnet", *BOTTOM_UP, "people")  # the models that read several --data as one set
# pifpaf's backbones: (field stride, neck width). An HRNet's fields come straight from its stride-4
# branch, and its neck is the top-down head's width (None) so that --init-backbone can fill it.
PIFPAF_BACKBONES = {"shufflenet_v2_x1_0": (8, 256), "hrnet_w18_small_v2": (4, None)}


def frame_size(width: int) -> tuple[int, int]:
    """A bottom-up network's input (width, height): 16:9, the height to the nearest multiple of 32
    (640 → 640×352, 960 → 960×544)."""
    return (width, max(32, round(width * 9 / 16 / 32) * 32))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("model", choices=sorted(DEFAULTS), help="which network to train")
    parser.add_argument(
        "--data",
        type=Path,
        nargs="+",
        required=True,
        metavar="DIR",
        help="training dataset directory (hrnet, higherhrnet, pifpaf, people: one or more, read as one set)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        help="checkpoint file to write (.pt); an existing one is only continued, with --resume",
    )
    parser.add_argument(
        "--val",
        type=Path,
        nargs="+",
        metavar="DIR",
        help="validation dataset directory (default: a subset of --data; people: one or more)",
    )
    parser.add_argument(
        "--classes",
        metavar="NAMES",
        help="people: its heatmap classes, comma-separated, person first, then support-equipment "
        f"classes ({', '.join(PEOPLE_EXTRA_CLASSES)}); default person. With --init from a detector of "
        "fewer classes, the new classes' channels start fresh and the rest is loaded",
    )
    parser.add_argument("--epochs", type=int, help="epochs (default: detector 12, hrnet 30, encdec 30)")
    parser.add_argument(
        "--batch-size", type=int, help="batch size (default: detector 4, hrnet 16, encdec 32)"
    )
    parser.add_argument(
        "--lr", type=float, help="peak learning rate of AdamW (default: 3e-4 detector, 1e-3 others)"
    )
    parser.add_argument("--weight-decay", type=float, default=1e-4, help="AdamW weight decay (default 1e-4)")
    parser.add_argument("--warmup-steps", type=int, default=100, help="linear warm-up steps (default 100)")
    parser.add_argument(
        "--seed", type=int, default=0, help="seed of weights, data order and augmentation (default 0)"
    )
    parser.add_argument(
        "--init",
        type=Path,
        metavar="CKPT",
        help="start from the weights of CKPT (a shipped or training checkpoint of the same model and "
        "configuration), with a new optimizer and schedule: how a run continues from weights "
        "committed by an earlier run (--resume needs the full training checkpoint)",
    )
    parser.add_argument(
        "--init-backbone",
        type=Path,
        metavar="CKPT",
        help="bottom-up: start from a trained top-down hrnet checkpoint (e.g. "
        "src/patriot/weights/hrnet.pt): its backbone, its fusion layer and, for every class, its "
        "heatmaps (higherhrnet: the stride-4 heatmaps; pifpaf, whose backbone is then that HRNet: "
        "the CIF confidences); higherhrnet's tags and stride-2 stage and pifpaf's vectors and CAF "
        "start fresh (from scratch the first CPU epochs only left the all-zero plateau)",
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue CKPT exactly (starts afresh if CKPT is absent)"
    )
    parser.add_argument(
        "--device", default="auto", help="auto (cuda if available, else cpu), cpu, cuda, cuda:1, ..."
    )
    add_threads_argument(parser)
    parser.add_argument("--workers", type=int, default=0, help="data-loading worker processes (default 0)")
    parser.add_argument(
        "--checkpoint-every",
        type=int,
        default=200,
        metavar="N",
        help="steps between checkpoints (default 200)",
    )
    parser.add_argument(
        "--checkpoint-minutes",
        type=float,
        default=5.0,
        metavar="M",
        help="minutes between checkpoints (default 5)",
    )
    parser.add_argument(
        "--log-every", type=int, default=10, metavar="N", help="steps between log lines (default 10)"
    )
    parser.add_argument(
        "--max-steps", type=int, help="stop after this many steps in all (smoke runs, timing)"
    )
    parser.add_argument(
        "--val-limit", type=int, default=200, help="validation images/crops per epoch (default 200)"
    )
    parser.add_argument("--no-val", action="store_true", help="skip validation")
    parser.add_argument(
        "--input-size",
        type=int,
        help="crop side in px (hrnet default 256, encdec default 128); bottom-up: frame width (default "
        "640); people: the frame width it runs at (default 960)",
    )
    parser.add_argument(
        "--crop",
        type=int,
        default=0,
        metavar="N",
        help="bottom-up: train on N×N windows (a multiple of 32) of the frame resized to the input "
        "size, mostly centred on an aircraft; the network still runs on whole frames (default 0: "
        "whole frames); people: the N×N training windows, mostly near a person (default 256)",
    )
    parser.add_argument(
        "--min-size", type=int, default=360, help="detector input short side in px (default 360)"
    )
    parser.add_argument(
        "--max-size", type=int, default=640, help="detector input long side in px (default 640)"
    )
    parser.add_argument(
        "--camera-effects",
        type=float,
        default=0.0,
        metavar="P",
        help="detector: also degrade each training image as real cameras do, each effect with "
        "probability P: a low-sun colour cast, haze toward a grey-blue airlight, motion blur and JPEG "
        "compression (on top of the colour jitter, blur and noise; default 0: none)",
    )
    parser.add_argument(
        "--repeat-factor",
        type=float,
        metavar="T",
        help="detector: repeat-factor sampling (LVIS): each epoch shows an image max(1, sqrt(T / f)) "
        "times over its rarest class, f the fraction of training images with that class, rounded "
        "at random per epoch and seed; T a fraction of images in (0, 1] (default: each image once)",
    )
    parser.add_argument(
        "--confidence-loss",
        choices=CONFIDENCE_LOSS_NAMES,
        default="balanced",
        help="pifpaf: the field confidence loss (default balanced: BCE averaged over positive and "
        "background cells apart; focal: focal BCE summed over all cells over the positives, which "
        "keeps the hard negatives on the aircraft from drowning in the easy background)",
    )
    parser.add_argument(
        "--backbone",
        choices=PIFPAF_BACKBONES,
        help="pifpaf: shufflenet_v2_x1_0 (fields at stride 8; the default) or hrnet_w18_small_v2 "
        "(the top-down hrnet's network, fields at stride 4; the default with --init-backbone)",
    )
    parser.add_argument(
        "--heatmap-loss",
        choices=HEATMAP_LOSS_NAMES,
        default="balanced",
        help="higherhrnet: the heatmap loss (default balanced: squared error averaged inside the "
        "keypoints' Gaussians and outside apart, so that an all-zero prediction is not the cheap "
        "start it is on a whole frame; mse: the paper's plain mean, which sat on that plateau "
        "in CPU runs from scratch)",
    )
    parser.add_argument(
        "--tag-weight",
        type=float,
        default=1e-3,
        help="higherhrnet: the weight of the associative-embedding (pull + push) loss beside the "
        "heatmap loss (default 1e-3, the paper's beside its plain MSE; with the balanced heatmap "
        "loss, ≈ 100× larger, 0.1 gives the tags the same share)",
    )
    parser.add_argument(
        "--tag-push",
        choices=PUSH_LOSSES,
        default="hinge",
        help="higherhrnet: the push between instances' tags (default hinge: CornerNet's max(0, 1 − |d|); "
        "exp: the paper's exp(−d²/2), whose gradient vanishes where a fresh tag head starts, all tags alike)",
    )
    parser.add_argument(
        "--export",
        type=Path,
        metavar="PATH",
        help="also write a shipping copy (float16, no training state; replaced if it exists)",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar (logs still written)")


def canonical_command(args: argparse.Namespace, config, size: int | None) -> str:
    """The full command line with every resolved option (recorded in the checkpoint)."""
    parts = ["patriot", "train", args.model, "--data", *map(str, as_list(args.data)), "--out", str(args.out)]
    if args.val:
        parts += ["--val", *map(str, as_list(args.val))]
    if args.model == "people" and args.classes:
        parts += ["--classes", ",".join(people_classes(args.classes))]
    parts += [
        "--epochs",
        str(config.epochs),
        "--batch-size",
        str(config.batch_size),
        "--lr",
        f"{config.lr:g}",
        "--seed",
        str(config.seed),
    ]
    parts += ["--weight-decay", f"{config.weight_decay:g}", "--warmup-steps", str(config.warmup_steps)]
    if size is not None:
        parts += ["--input-size", str(size)]
    if args.model == "detector":
        parts += ["--min-size", str(args.min_size), "--max-size", str(args.max_size)]
        if args.camera_effects:
            parts += ["--camera-effects", f"{args.camera_effects:g}"]
        if args.repeat_factor is not None:
            parts += ["--repeat-factor", f"{args.repeat_factor:g}"]
    if args.model == "pifpaf":
        parts += ["--confidence-loss", args.confidence_loss, "--backbone", pifpaf_backbone(args)]
    if args.model == "higherhrnet":
        parts += ["--heatmap-loss", args.heatmap_loss, "--tag-weight", f"{args.tag_weight:g}"]
        parts += ["--tag-push", args.tag_push]
    if args.model in BOTTOM_UP and args.crop:
        parts += ["--crop", str(args.crop)]
    if args.model == "people":
        parts += ["--crop", str(args.crop or PEOPLE_CROP)]
    if config.max_steps is not None:
        parts += ["--max-steps", str(config.max_steps)]
    if config.init is not None:
        parts += ["--init", config.init]
    if config.init_backbone is not None:
        parts += ["--init-backbone", config.init_backbone]
    return shlex.join(parts)


def build_task(args: argparse.Namespace, size: int | None):
    from patriot.data.coco_dataset import load_coco
    from patriot.models.detector import DetectorConfig
    from patriot.models.encdec import EncDecConfig
    from patriot.models.hrnet import HRNetConfig
    from patriot.training.tasks import DetectorTask, KeypointTask, YawTask, detector_augmentation

    if args.model in BOTTOM_UP:
        return build_bottom_up_task(args, size)
    if args.model == "people":
        return build_people_task(args, size)
    train_data = load_training_data(args.data)
    val_data = load_coco(args.val) if args.val else None
    if args.model == "detector":
        classes = detector_classes(train_data, args.init)
        config = DetectorConfig(classes, min_size=args.min_size, max_size=args.max_size)
        augmentation = detector_augmentation(args.camera_effects)
        return DetectorTask(train_data, val_data, config=config, augmentation=augmentation, seed=args.seed)
    if args.model == "hrnet":
        config = HRNetConfig(num_keypoints=len(train_data.keypoint_names), input_size=(size, size))
        return KeypointTask(train_data, val_data, config=config, seed=args.seed)
    return YawTask(train_data, val_data, config=EncDecConfig(input_size=size), seed=args.seed)


def detector_classes(train_data, init: Path | str | None) -> tuple[str, ...]:
    """The detector's classes: the training data's categories, or, continuing ``init``, that
    checkpoint's classes, so a dataset that lists categories it has no instance of (newer assets)
    still continues an older detector. Refused when the data has instances of a class ``init``
    lacks (its head has no output for it)."""
    if init is None:
        return tuple(train_data.class_names)
    from patriot.models.checkpoint import load_checkpoint

    known = tuple(load_checkpoint(init, "detector").config["class_names"])
    used = {
        train_data.categories[a["category_id"]]["name"]
        for anns in train_data.annotations.values()
        for a in anns
    }
    unknown = sorted(used - set(known))
    if unknown:
        raise PatriotError(
            f"--init {init}: the detector has no class {', '.join(unknown)} that the data labels"
        )
    return known


def as_list(value) -> list:
    return list(value) if isinstance(value, (list, tuple)) else [value]


def people_classes(text: str | None) -> tuple[str, ...]:
    """``--classes`` → the people detector's classes (person first); a one-line error naming a
    class it cannot learn, a repeated one or a missing person."""
    if text is None:
        return ("person",)
    names = tuple(n.strip() for n in text.split(","))
    if any(not n for n in names):
        raise PatriotError(f"--classes {text!r}: an empty class name (comma-separated names)")
    unknown = [n for n in names if n not in ("person", *PEOPLE_EXTRA_CLASSES)]
    if unknown:
        raise PatriotError(
            f"--classes: unknown class {', '.join(unknown)} (person, {', '.join(PEOPLE_EXTRA_CLASSES)})"
        )
    if len(set(names)) != len(names):
        raise PatriotError(f"--classes {text!r}: a class named twice")
    if names[0] != "person":
        raise PatriotError(f"--classes {text!r}: person must come first (the people detector's channel 0)")
    return names


def build_people_task(args: argparse.Namespace, size: int):
    from patriot.data.coco_dataset import load_coco
    from patriot.models.people import PeopleConfig
    from patriot.training.tasks_people import PeopleTask

    classes = people_classes(args.classes)
    train_data = [load_coco(d) for d in as_list(args.data)]
    val_data = [load_coco(d) for d in as_list(args.val)] if args.val else None
    config = PeopleConfig(input_width=size, train_crop=args.crop or PEOPLE_CROP, classes=classes)
    return PeopleTask(train_data, val_data, config=config, seed=args.seed)


def build_bottom_up_task(args: argparse.Namespace, size: int):
    from patriot.data.coco_dataset import load_coco
    from patriot.models.higherhrnet import HigherHRNetConfig
    from patriot.models.pifpaf import PifPafConfig
    from patriot.training.tasks import aircraft_category_names
    from patriot.training.tasks_bottomup import HigherHRNetTask, PifPafTask

    train_data = load_training_data(args.data)
    val_data = load_coco(args.val) if args.val else None
    classes = tuple(aircraft_category_names(train_data))
    if not classes:
        raise PatriotError(
            f"{' '.join(map(str, as_list(args.data)))}: no aircraft categories to train {args.model} on"
        )
    if args.model == "higherhrnet":
        config = HigherHRNetConfig(
            classes=classes,
            input_size=frame_size(size),
            heatmap_loss=args.heatmap_loss,
            tag_weight=args.tag_weight,
            tag_push=args.tag_push,
            train_crop=args.crop,
        )
        return HigherHRNetTask(train_data, val_data, config=config, seed=args.seed)
    backbone = pifpaf_backbone(args)
    stride, head_channels = PIFPAF_BACKBONES[backbone]
    config = PifPafConfig(
        classes=classes,
        input_size=frame_size(size),
        backbone=backbone,
        stride=stride,
        head_channels=head_channels,
        confidence_loss=args.confidence_loss,
        train_crop=args.crop,
    )
    return PifPafTask(train_data, val_data, config=config, seed=args.seed)


def pifpaf_backbone(args: argparse.Namespace) -> str:
    """--backbone, or its default: the top-down hrnet's with --init-backbone, else ShuffleNetV2."""
    if args.backbone:
        return args.backbone
    return "hrnet_w18_small_v2" if args.init_backbone else "shufflenet_v2_x1_0"


def check_people_options(args: argparse.Namespace) -> None:
    """Before any work: --classes and several --val are the people detector's, several --data
    the :data:`MULTI_DATA` models'. The others get their one --data back as a path, every model
    but people its one --val."""
    if args.model == "people":
        people_classes(args.classes)
        return
    if args.classes:
        raise PatriotError(f"--classes: people only ({args.model}'s classes come from its data)")
    several = {"--data": ", ".join(MULTI_DATA), "--val": "people"}
    for flag, value in (("--data", args.data), ("--val", args.val)):
        if (
            value is not None
            and len(as_list(value)) > 1
            and not (flag == "--data" and args.model in MULTI_DATA)
        ):
            raise PatriotError(f"{flag}: one directory for {args.model} (several only for {several[flag]})")
    args.data = as_list(args.data) if args.model in MULTI_DATA else as_list(args.data)[0]
    args.val = as_list(args.val)[0] if args.val else None


def load_training_data(data):
    """One --data directory or several (:data:`MULTI_DATA`) → one :class:`CocoSet`
    (:func:`patriot.data.coco_dataset.concatenate_coco`: images renumbered in turn, categories
    joined by name)."""
    from patriot.data.coco_dataset import concatenate_coco, load_coco

    return concatenate_coco([load_coco(root) for root in as_list(data)])


def check_outputs(args: argparse.Namespace) -> None:
    """Before the data is read: --out (and its log, and --export) can be written, and an existing
    --out is only continued with --resume."""
    from patriot.training.engine import log_path

    inputs = [*as_list(args.data), *as_list(args.val), args.init, args.init_backbone]
    check_output_file(args.out, inputs=inputs)
    check_output_file(log_path(args.out), inputs=inputs, flag="--out (log)")
    if args.out.exists() and not args.resume:
        raise PatriotError(f"{args.out}: exists; pass --resume to continue it or remove it to start over")
    if args.export is not None:
        check_output_file(args.export, inputs=[*inputs, args.out], flag="--export")


def run(args: argparse.Namespace) -> int:
    from patriot.models.checkpoint import export_checkpoint
    from patriot.training.engine import TrainConfig, train

    epochs, batch_size, lr, size = DEFAULTS[args.model]
    check_people_options(args)
    size = args.input_size or size
    if size is not None and (size < 32 or size % 32):
        raise PatriotError(f"--input-size {size}: must be a multiple of 32, at least 32")
    apply_threads(args.threads)
    config = TrainConfig(
        epochs=args.epochs or epochs,
        batch_size=args.batch_size or batch_size,
        lr=args.lr or lr,
        weight_decay=args.weight_decay,
        warmup_steps=args.warmup_steps,
        seed=args.seed,
        device=args.device,
        workers=args.workers,
        checkpoint_every=args.checkpoint_every,
        checkpoint_minutes=args.checkpoint_minutes,
        log_every=args.log_every,
        max_steps=args.max_steps,
        val_limit=args.val_limit,
        validate=not args.no_val,
        progress=not args.no_progress,
        init=str(args.init) if args.init else None,
        init_backbone=str(args.init_backbone) if args.init_backbone else None,
        repeat_factor=args.repeat_factor,
    )
    if config.epochs < 1 or config.batch_size < 1:
        raise PatriotError("--epochs and --batch-size must be at least 1")
    if args.crop and (args.model not in (*BOTTOM_UP, "people") or args.crop < 32 or args.crop % 32):
        raise PatriotError(
            f"--crop {args.crop}: bottom-up and people models only, a multiple of 32, at least 32"
        )
    if not 0.0 <= args.camera_effects <= 1.0:
        raise PatriotError(f"--camera-effects {args.camera_effects:g}: a probability, from 0 to 1")
    if args.camera_effects and args.model != "detector":
        raise PatriotError(
            f"--camera-effects: detector only ({args.model}'s augmentation is fixed by its recipe)"
        )
    if args.repeat_factor is not None and args.model != "detector":
        raise PatriotError(f"--repeat-factor: detector only ({args.model} trains on crops or windows)")
    if args.repeat_factor is not None and not 0.0 < args.repeat_factor <= 1.0:
        raise PatriotError(
            f"--repeat-factor {args.repeat_factor:g}: a fraction of images, above 0 and at most 1"
        )
    if args.backbone and args.model != "pifpaf":
        raise PatriotError(f"--backbone: pifpaf only ({args.model}'s backbone is fixed by its recipe)")
    check_outputs(args)
    task = build_task(args, size)
    checkpoint = train(
        task, config, args.out, resume=args.resume, command=canonical_command(args, config, size)
    )
    done = bool(checkpoint.training and checkpoint.training.get("finished"))
    summary = ", ".join(f"{k}={v}" for k, v in checkpoint.metrics.items())
    print(f"wrote {args.out}" + (f" ({summary})" if summary else ""))
    if not done:
        return STOPPED
    if args.export:
        export_checkpoint(args.out, args.export)
        print(f"wrote {args.export} (shipping copy)")
    return 0
