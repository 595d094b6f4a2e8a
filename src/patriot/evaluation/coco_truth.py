"""Inputs of the evaluation read from a rendered folder's COCO ``annotations.json`` (SPEC 3).

- :func:`observable_from_coco`: (frame, asset id) → whether the asset shows at least
  ``min_visible`` visible keypoints (v = 2) in some camera — the mask for "% in spec while
  observable" and for the shaded spans of the error plots.
- :func:`truth_keypoints_from_coco`: the truth keypoints per (frame, camera) as
  :class:`~patriot.records.Keypoints`, confidence 1 where the keypoint counts, for
  :func:`~patriot.evaluation.keypoint_metrics.keypoint_pixel_errors`.

Malformed files raise a one-line :class:`~patriot.errors.PatriotError` naming the field.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from patriot.errors import PatriotError
from patriot.records import Keypoints


def _annotations(coco: dict[str, Any], where: str) -> Iterator[tuple[int, str, str, str, np.ndarray]]:
    """Yield (frame, camera, class name, asset id, (k, 3) keypoints [x, y, v]) per annotation."""
    try:
        images = {image["id"]: image for image in coco["images"]}
        categories = {category["id"]: category["name"] for category in coco["categories"]}
        annotations = coco["annotations"]
    except (KeyError, TypeError) as exc:
        raise PatriotError(f"{where}: missing or malformed field {exc}") from None
    for index, annotation in enumerate(annotations):
        label = f"{where}: annotations[{index}]"
        try:
            image = images[annotation["image_id"]]
            frame, camera = int(image["frame"]), str(image["camera"])
            class_name = categories[annotation["category_id"]]
            asset_id = str(annotation["asset_id"])
            keypoints = np.asarray(annotation["keypoints"], dtype=float).reshape(-1, 3)
        except KeyError as exc:
            raise PatriotError(f"{label}: missing or unknown {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise PatriotError(f"{label}: bad value ({exc})") from None
        yield frame, camera, class_name, asset_id, keypoints


def observable_from_coco(
    coco: dict[str, Any], min_visible: int = 6, where: str = "annotations.json"
) -> dict[tuple[int, str], bool]:
    """(frame, asset id) → True when some camera sees ≥ ``min_visible`` keypoints with v = 2.

    Every annotated (frame, asset) gets an entry; an asset with no annotation in a frame (outside
    every image) has none, which :func:`~patriot.evaluation.pose_metrics.evaluate_poses` reads as
    not observable.
    """
    observable: dict[tuple[int, str], bool] = {}
    for frame, _camera, _class_name, asset_id, keypoints in _annotations(coco, where):
        visible = int(np.count_nonzero(keypoints[:, 2] == 2))
        key = (frame, asset_id)
        observable[key] = observable.get(key, False) or visible >= min_visible
    return observable


def truth_keypoints_from_coco(
    coco: dict[str, Any], include_occluded: bool = False, where: str = "annotations.json"
) -> list[tuple[int, Keypoints]]:
    """The truth keypoints of every annotation as (frame, Keypoints) pairs.

    xy: (k, 2) pixels as annotated; confidence: 1 for v = 2 (and for v = 1 with
    ``include_occluded``), else 0. ``asset_id`` is the annotation's; ``box`` its ``bbox`` turned
    into [x0, y0, x1, y1] when present.
    """
    boxes = {}
    for index, annotation in enumerate(coco.get("annotations", [])):
        bbox = annotation.get("bbox") if isinstance(annotation, dict) else None
        if bbox is not None and len(bbox) == 4:
            x, y, w, h = (float(v) for v in bbox)
            boxes[index] = np.array([x, y, x + w, y + h])
    pairs = []
    for index, (frame, camera, class_name, asset_id, keypoints) in enumerate(_annotations(coco, where)):
        counted = (keypoints[:, 2] == 2) | (include_occluded & (keypoints[:, 2] == 1))
        pairs.append(
            (
                frame,
                Keypoints(
                    camera=camera,
                    class_name=class_name,
                    xy=keypoints[:, :2],
                    confidence=counted.astype(float),
                    asset_id=asset_id,
                    box=boxes.get(index),
                ),
            )
        )
    return pairs
