"""The record of each shipped weights file (after torchvision's ``Weights``): its sha256, the
network, the command and data that made it and its validation numbers (README.md beside this
file tells the story). :func:`check_shipped_weights` holds a shipped file to its record when it is
loaded, so weights replaced without their record are refused; files elsewhere (``$PATRIOT_WEIGHTS``,
an explicit ``--checkpoint``) have no record and are not checked. Free of torch."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources
from pathlib import Path

from patriot.errors import PatriotError

SHIPPED_DIR = Path(str(resources.files("patriot"))) / "weights"

DATA_D = (
    "data D: `patriot synth --out runs/dataD --scenes 600 --seed 2 --scale 0.5 --val-fraction 0.05` "
    "(570 training scenes, 3429 images at 960×540, all three aircraft types, people and tractors)"
)
DATA_C_VAL = (
    "data C's validation set: `references/make_data.sh 200 runs/dataC` "
    "(`patriot synth --scenes 200 --seed 1 --scale 0.5 --val-fraction 0.1`, 114 images)"
)


@dataclass(frozen=True)
class WeightsRecord:
    """One shipped weights file. ``validation``: metric name (the checkpoint's own ``metrics``
    keys) → value on ``validation_data``, to three significant figures (px, degrees, metres, or
    a fraction, as the name says); ``log``: the training log beside the file."""

    file: str
    sha256: str
    model: str  # patriot.models.MODEL_NAMES: the checkpoint's model_name
    network: str
    command: str  # the last `patriot train` command, as the checkpoint records it
    recipe: str  # how to make it again
    data: str
    validation_data: str
    validation: dict[str, float]
    log: str


SHIPPED_WEIGHTS: dict[str, WeightsRecord] = {
    record.file: record
    for record in (
        WeightsRecord(
            file="detector.pt",
            sha256="dafcf6f0f9bbd9a99465d24462f2934536ce016f5370eeb17c0bdec5b05cd55f",
            model="detector",
            network="Faster R-CNN MobileNetV3-FPN, trained at 288×512, run at 360×640",
            command="patriot train detector --data runs/dataD/train --out runs/train/detector-det2.pt "
            "--val runs/dataC/val --epochs 2 --batch-size 2 --lr 0.00015 --seed 3 --weight-decay 0.0001 "
            "--warmup-steps 50 --min-size 288 --max-size 512 --init src/patriot/weights/detector.pt",
            recipe="5 epochs from scratch (seed 2), 2 more from that export (seed 3, lr 1.5e-4, 50 warm-up "
            "steps), then the input size of the highest aircraft box AP on the validation images "
            "(benchmarks/detector_input_size.py): references/train_topdown.sh",
            data=DATA_D,
            validation_data=DATA_C_VAL + ", at the training input size 288×512, every class",
            validation={"bbox_AP": 0.122, "bbox_AP50": 0.263, "bbox_AP75": 0.0935, "bbox_AP_large": 0.669},
            log="detector.log.jsonl",
        ),
        WeightsRecord(
            file="hrnet.pt",
            sha256="890a7425778cda9f7249647a4a71df6af5b7ef09c51060cdc4b83bf3e7ef43d3",
            model="hrnet",
            network="HRNet-W18-small-v2, 192 px crops",
            command="patriot train hrnet --data runs/dataD/train --out runs/train/hrnet-scratchD.pt "
            "--val runs/dataC/val --epochs 10 --batch-size 16 --lr 0.001 --seed 2 --weight-decay 0.0001 "
            "--warmup-steps 100 --input-size 192",
            recipe="SEED=2 DATA=runs/dataD VAL=runs/dataC/val HRNET_EPOCHS=10 references/train_topdown.sh hrnet",
            data=DATA_D,
            validation_data=DATA_C_VAL + ", keypoints on the true boxes with DARK decoding",
            validation={"px_median": 1.65, "px_p95": 10.1, "oks_AP": 0.209, "oks_AP50": 0.408},
            log="hrnet.log.jsonl",
        ),
        WeightsRecord(
            file="encdec.pt",
            sha256="0e7f3ecc30196ae299e114324fced89e438cb4105182c1119bd6ccd1f21a61d6",
            model="encdec",
            network="encoder-decoder, 8 yaw bins + reference point, 128 px crops",
            command="patriot train encdec --data runs/dataD/train --out runs/train/encdec-scratchD-s2.pt "
            "--val runs/dataC/val --epochs 11 --batch-size 32 --lr 0.001 --seed 2 --weight-decay 0.0001 "
            "--warmup-steps 100 --input-size 128",
            recipe="SEED=2 DATA=runs/dataD VAL=runs/dataC/val ENCDEC_EPOCHS=11 references/train_topdown.sh encdec",
            data=DATA_D,
            validation_data=DATA_C_VAL,
            validation={
                "yaw_median_deg": 5.09,
                "yaw_p95_deg": 43.4,
                "yaw_within_0.5deg": 0.0575,
                "yaw_within_2deg": 0.233,
                "ref_median_m": 1.42,
                "ref_within_1m": 0.37,
                "sigma_yaw_deg": 5.76,
                "sigma_reference_px": 7.87,
            },
            log="encdec.log.jsonl",
        ),
        WeightsRecord(
            file="pifpaf.pt",
            sha256="ebf40586078662b444785e57118efd36bc35bcaaf013f8c5e1dfaf610667cca9",
            model="pifpaf",
            network="pifpaf (CIF + CAF) on the HRNet-W18-small-v2 of hrnet.pt, fields at stride 4, 960×544 input",
            command="patriot train pifpaf --data runs/dataD/train --out runs/train/pifpaf-pt2.pt "
            "--val runs/dataC/val --epochs 2 --batch-size 8 --lr 0.0005 --seed 7 --weight-decay 0.0001 "
            "--warmup-steps 100 --input-size 960 --confidence-loss balanced --backbone hrnet_w18_small_v2 "
            "--crop 320 --init runs/train/pifpaf-pt2-from.pt",
            recipe="one epoch from hrnet.pt (--init-backbone, seed 6), then two from that export (seed 7): "
            "references/train_bottomup.sh",
            data=DATA_D + ", 320-px windows at 960 px",
            validation_data=DATA_C_VAL + ", 60 frames at the instance selection's min_score",
            validation={
                "selection_min_score": 0.7,
                "selection_recall": 0.789,
                "selection_false_per_frame": 3.07,
                "selection_f1": 0.642,
                "px_median": 11.4,
            },
            log="pifpaf.log.jsonl",
        ),
        WeightsRecord(
            file="pifpaf_shufflenet.pt",
            sha256="c886c8239312626b7db1652df527e8ef0d771bee6ae96f50596193b44913b318",
            model="pifpaf",
            network="pifpaf (CIF + CAF) on a torchvision ShuffleNetV2 ×1.0 from scratch, fields at stride 8, "
            "640×352 input",
            command="patriot train pifpaf --data runs/dataD/train --out runs/train/pifpaf-sn3.pt "
            "--val runs/dataC/val --epochs 3 --batch-size 8 --lr 0.0003 --seed 2 --weight-decay 0.0001 "
            "--warmup-steps 100 --input-size 640 --confidence-loss balanced --backbone shufflenet_v2_x1_0 "
            "--crop 320 --init runs/train/pifpaf-sn3-from.pt",
            recipe="four epochs from scratch (seed 0), three from that export at lr 5e-4 (seed 1), three more "
            "from that one at lr 3e-4 (seed 2): references/train_bottomup.sh",
            data=DATA_D + ", 320-px windows at 640 px",
            validation_data=DATA_C_VAL + ", 60 frames at the instance selection's min_score",
            validation={
                "selection_min_score": 0.7,
                "selection_recall": 0.706,
                "selection_false_per_frame": 3.7,
                "selection_f1": 0.562,
                "px_median": 18.2,
            },
            log="pifpaf_shufflenet.log.jsonl",
        ),
        WeightsRecord(
            file="higherhrnet.pt",
            sha256="d36a71e417baca1c24aaf7323046f633f738132d0b32491d2fc8ede76e5050e4",
            model="higherhrnet",
            network="HigherHRNet on an HRNet-W18-small-v2, heatmaps at strides 4 and 2, tags at 4, 960×544 input",
            command="patriot train higherhrnet --data runs/dataD/train --out runs/train/higherhrnet-td3sel.pt "
            "--val runs/dataC/val --epochs 1 --batch-size 4 --lr 0.001 --seed 5 --weight-decay 0.0001 "
            "--warmup-steps 100 --input-size 960 --heatmap-loss balanced --tag-weight 0.1 --tag-push hinge "
            "--crop 320 --max-steps 0 --init runs/weights_td3/higherhrnet.pt",
            recipe="one epoch from an earlier top-down hrnet (--init-backbone, seed 5, tags weighed 0.1), then "
            "a validation-only run that sets min_score: references/train_bottomup.sh",
            data=DATA_D + ", 320-px windows at 960 px",
            validation_data=DATA_C_VAL + ", 60 frames at the instance selection's min_score",
            validation={
                "selection_min_score": 0.25,
                "selection_recall": 0.226,
                "selection_false_per_frame": 4.03,
                "selection_f1": 0.214,
                "px_median": 56.2,
            },
            log="higherhrnet.log.jsonl",
        ),
        WeightsRecord(
            file="people.pt",
            sha256="e4fdfeb1129be9a05ff78196b875ba18b065cc0b9559d981861f9c8bfeea7172",
            model="people",
            network="centre-point people detector (stride-4 heatmap + box head) on timm regnetx_002, 960 px wide frames",
            command="patriot train people --data /work/main/runs/dataD/train --out runs/people/people.pt "
            "--val /work/main/runs/dataC/val --epochs 16 --batch-size 16 --lr 0.002 --seed 0 "
            "--weight-decay 0.0001 --warmup-steps 100 --input-size 960 --crop 256",
            recipe="patriot train people --data runs/dataD/train --val runs/dataC/val --out runs/people/people.pt "
            "--epochs 16 --batch-size 16 --lr 2e-3 --seed 0 --threads 1 --val-limit 114 "
            "--export src/patriot/weights/people.pt",
            data=DATA_D,
            validation_data=DATA_C_VAL + ", whole frames; recall and F1 at the chosen score 0.4, IoU ≥ 0.3",
            validation={"bbox_AP": 0.274, "bbox_AP50": 0.738, "best_f1": 0.859, "best_f1_score": 0.4},
            log="people.log.jsonl",
        ),
    )
}


@lru_cache(maxsize=64)
def _sha256(path: Path, mtime_ns: int, size: int) -> str:
    """Hex sha256 of the file at ``path``; the stat fields make a changed file a new cache entry."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes, computed once per process for each (path, mtime, size)."""
    resolved = Path(path).resolve()
    stat = resolved.stat()
    return _sha256(resolved, stat.st_mtime_ns, stat.st_size)


def check_shipped_weights(path: str | Path) -> None:
    """Raise a one-line :class:`PatriotError` when ``path`` is a weights file in
    :data:`SHIPPED_DIR` whose bytes are not its record's (or that has no record); a file anywhere
    else passes unread."""
    resolved = Path(path).resolve()
    if resolved.parent != SHIPPED_DIR.resolve() or resolved.suffix != ".pt":
        return
    record = SHIPPED_WEIGHTS.get(resolved.name)
    if record is None:
        raise PatriotError(f"{path}: a shipped weights file with no record in patriot/weights/records.py")
    if file_sha256(resolved) != record.sha256:
        raise PatriotError(
            f"{path}: its sha256 is not the one in patriot/weights/records.py (the file changed "
            "without its record: record the new weights' sha256, command, data and validation there)"
        )
