"""Label overlays for checking a dataset by eye: boxes, keypoints coloured by visibility, skeletons.

Per image: the visible box (solid, one colour per asset), the amodal box (thin grey), the asset id, every
labelled keypoint (v = 2 filled green, v = 1 hollow orange) and the skeleton between labelled
keypoints. Drawing is OpenCV's, at sub-pixel precision (``shift``) in the SPEC 1 convention, which is
also OpenCV's (pixel centres at integers). Contact sheets tile several overlays into one image.
"""

from __future__ import annotations

import sys
import zlib
from collections import defaultdict
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

from patriot.errors import PatriotError
from patriot.io import read_json
from patriot.outputs import output_directory, prepare_output_dir

VISIBLE_COLOR = (60, 220, 60)  # BGR
OCCLUDED_COLOR = (0, 140, 255)
AMODAL_COLOR = (170, 170, 170)
# one colour per asset (by its id), so that neighbours are told apart
PALETTE = [
    (255, 200, 0),
    (255, 90, 200),
    (200, 120, 255),
    (0, 230, 255),
    (80, 80, 255),
    (255, 255, 255),
    (0, 180, 120),
    (140, 220, 255),
]
SHIFT = 4  # fixed-point bits for sub-pixel drawing


def fixed_point(x: float, y: float) -> tuple[int, int]:
    """(x, y) px as OpenCV's fixed-point drawing coordinates (``SHIFT`` fractional bits), so lines
    and circles land at sub-pixel positions."""
    return round(x * (1 << SHIFT)), round(y * (1 << SHIFT))


def draw_annotations(
    image: np.ndarray, annotations: list[dict[str, Any]], categories: dict[int, dict[str, Any]]
) -> np.ndarray:
    """A copy of ``image`` (H, W, 3) BGR with the COCO ``annotations`` of that image drawn on it."""
    out = image.copy()
    scale = max(1.0, out.shape[1] / 960.0)  # line widths and radii grow with the image
    thick = max(1, round(1.5 * scale))
    radius = 2.5 * scale
    for annotation in annotations:
        category = categories[annotation["category_id"]]
        color = PALETTE[zlib.crc32(str(annotation.get("asset_id", annotation["id"])).encode()) % len(PALETTE)]
        if "amodal_bbox" in annotation:
            x, y, w, h = annotation["amodal_bbox"]
            cv2.rectangle(
                out, fixed_point(x, y), fixed_point(x + w, y + h), AMODAL_COLOR, 1, cv2.LINE_AA, SHIFT
            )
        x, y, w, h = annotation["bbox"]
        cv2.rectangle(out, fixed_point(x, y), fixed_point(x + w, y + h), color, thick, cv2.LINE_AA, SHIFT)
        label = f"{annotation.get('asset_id', annotation['id'])} {category['name']}"
        cv2.putText(
            out,
            label,
            (int(x), max(12, int(y) - 4)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4 * scale,
            color,
            thick,
            cv2.LINE_AA,
        )
        keypoints = np.asarray(annotation.get("keypoints") or [], dtype=float).reshape(-1, 3)
        if not len(keypoints):
            continue
        for a, b in category.get("skeleton", []):
            pa, pb = keypoints[a - 1], keypoints[b - 1]
            if pa[2] > 0 and pb[2] > 0:
                both_visible = pa[2] == 2 and pb[2] == 2
                cv2.line(
                    out,
                    fixed_point(*pa[:2]),
                    fixed_point(*pb[:2]),
                    color if both_visible else OCCLUDED_COLOR,
                    1,
                    cv2.LINE_AA,
                    SHIFT,
                )
        for x_kp, y_kp, v in keypoints:
            if v == 2:
                cv2.circle(
                    out,
                    fixed_point(x_kp, y_kp),
                    int(radius * (1 << SHIFT)),
                    VISIBLE_COLOR,
                    -1,
                    cv2.LINE_AA,
                    SHIFT,
                )
            elif v == 1:
                cv2.circle(
                    out,
                    fixed_point(x_kp, y_kp),
                    int(radius * (1 << SHIFT)),
                    OCCLUDED_COLOR,
                    thick,
                    cv2.LINE_AA,
                    SHIFT,
                )
    return out


def contact_sheet(images: list[np.ndarray], columns: int = 3, width: int = 640) -> np.ndarray:
    """Tile images (each resized to ``width`` px wide, aspect kept) into a grid."""
    tiles = [
        cv2.resize(im, (width, round(im.shape[0] * width / im.shape[1])), interpolation=cv2.INTER_AREA)
        for im in images
    ]
    height = max(t.shape[0] for t in tiles)
    rows = []
    for start in range(0, len(tiles), columns):
        row = [np.pad(t, ((0, height - t.shape[0]), (0, 0), (0, 0))) for t in tiles[start : start + columns]]
        row += [np.zeros((height, width, 3), np.uint8)] * (columns - len(row))
        rows.append(np.concatenate(row, axis=1))
    return np.concatenate(rows, axis=0)


def dataset_dirs(root: Path) -> list[tuple[str, Path]]:
    """The dataset directories under ``root``: itself, or its split subdirectories (synth)."""
    if (root / "annotations.json").exists():
        return [("", root)]
    splits = (
        [(p.name, p) for p in sorted(root.iterdir()) if (p / "annotations.json").exists()]
        if root.is_dir()
        else []
    )
    if not splits:
        raise PatriotError(f"{root}: no annotations.json there or in a subdirectory (train/, val/)")
    return splits


def write_overlays(
    dataset: str | Path,
    out_dir: str | Path,
    limit: int = 24,
    per_sheet: int = 9,
    progress: bool = True,
    force: bool = False,
) -> int:
    """Overlays of up to ``limit`` images per dataset directory, plus contact sheets; returns the count.

    Images are chosen evenly over the dataset among those with at least one annotation (all images
    when none has any), so a short limit still shows every camera and the whole time span.
    ``out_dir`` is checked first (:func:`patriot.outputs.prepare_output_dir`; ``force`` replaces
    a directory that is not a PATRIOT output).
    """
    root = Path(dataset)
    if limit < 1:
        raise PatriotError(f"--limit must be at least 1, got {limit}")
    target = prepare_output_dir(out_dir, "show", force=force, inputs=[root])
    dataset_dirs(root)  # a directory without annotations is an error before anything is written
    written = 0
    with output_directory(target) as tmp:
        for split, directory in dataset_dirs(root):
            document = read_json(directory / "annotations.json")
            try:
                categories = {c["id"]: c for c in document["categories"]}
                by_image: dict[int, list[dict[str, Any]]] = defaultdict(list)
                for annotation in document["annotations"]:
                    by_image[annotation["image_id"]].append(annotation)
                images = document["images"]
            except (KeyError, TypeError) as exc:
                raise PatriotError(
                    f"{directory / 'annotations.json'}: not a COCO file (missing {exc})"
                ) from None
            candidates = [i for i in images if by_image.get(i["id"])] or images
            chosen = [
                candidates[int(k)]
                for k in np.unique(np.linspace(0, len(candidates) - 1, min(limit, len(candidates))).round())
            ]
            target = tmp / split if split else tmp
            (target / "images").mkdir(parents=True, exist_ok=True)
            overlays = []
            for image in tqdm(
                chosen, desc=f"show {split or root.name}", unit="img", file=sys.stderr, disable=not progress
            ):
                picture = cv2.imread(str(directory / image["file_name"]), cv2.IMREAD_COLOR)
                if picture is None:
                    raise PatriotError(f"{directory / image['file_name']}: missing or not an image")
                overlay = draw_annotations(picture, by_image.get(image["id"], []), categories)
                caption = f"{image.get('camera', '')} frame {image.get('frame', image['id'])}"
                cv2.putText(
                    overlay, caption, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2, cv2.LINE_AA
                )
                name = (
                    Path(image["file_name"])
                    .with_suffix("")
                    .as_posix()
                    .removeprefix("frames/")
                    .replace("/", "_")
                )
                cv2.imwrite(str(target / "images" / f"{name}.png"), overlay)
                overlays.append(overlay)
                written += 1
            for sheet, start in enumerate(range(0, len(overlays), per_sheet)):
                cv2.imwrite(
                    str(target / f"sheet_{sheet:03d}.png"), contact_sheet(overlays[start : start + per_sheet])
                )
    return written
