"""Affine crops around boxes: shared by the training datasets and the top-down pipelines, so a
network sees the same crop geometry in training and at run time.

A crop is a 2×3 affine ``A`` (OpenCV convention, pixel centres at integers, SPEC 1) mapping image
pixels to crop pixels: ``crop = A @ [x, y, 1]``; :func:`cv2.warpAffine` samples the crop with it.
"""

from __future__ import annotations

import math

import cv2
import numpy as np


def box_to_centre_size(
    box_xyxy: np.ndarray, aspect: float, padding: float = 1.25
) -> tuple[np.ndarray, np.ndarray]:
    """A box [x0, y0, x1, y1] → crop centre (2,) and size (2,) (w, h) in image pixels: the box grown
    to the crop's aspect ratio (w / h) and multiplied by ``padding``."""
    box = np.asarray(box_xyxy, dtype=float).reshape(4)
    centre = np.array([(box[0] + box[2]) / 2, (box[1] + box[3]) / 2])
    width, height = max(box[2] - box[0], 1.0), max(box[3] - box[1], 1.0)
    if width > aspect * height:
        height = width / aspect
    else:
        width = height * aspect
    return centre, np.array([width, height]) * padding


def crop_affine(
    centre: np.ndarray,
    size: np.ndarray,
    output_size: tuple[int, int],
    rotation_deg: float = 0.0,
    flip: bool = False,
) -> np.ndarray:
    """The (2, 3) affine taking the image region of ``size`` (w, h) around ``centre`` to a crop of
    ``output_size`` (W, H) pixels, the content turned by ``rotation_deg`` and mirrored left-right
    about the crop's centre when ``flip``. Only ``size[0]`` sets the scale (keep the aspects equal)."""
    out_w, out_h = output_size
    scale = out_w / float(size[0])
    angle = math.radians(rotation_deg)
    cos, sin = math.cos(angle) * scale, math.sin(angle) * scale
    # rotate+scale about the centre, then move the centre to the crop's centre
    linear = np.array([[cos, sin], [-sin, cos]])
    if flip:
        linear = np.array([[-1.0, 0.0], [0.0, 1.0]]) @ linear
    crop_centre = np.array([(out_w - 1) / 2.0, (out_h - 1) / 2.0])
    translation = crop_centre - linear @ np.asarray(centre, dtype=float)
    return np.hstack([linear, translation[:, None]])


def compose_affine(outer: np.ndarray, inner: np.ndarray) -> np.ndarray:
    """The (2, 3) affine ``outer ∘ inner`` (apply ``inner`` first)."""
    outer3 = np.vstack([outer, [0.0, 0.0, 1.0]])
    inner3 = np.vstack([inner, [0.0, 0.0, 1.0]])
    return (outer3 @ inner3)[:2]


def fit_size(width: int, height: int, min_size: int, max_size: int) -> tuple[int, int]:
    """(W, H) of an image scaled so its short side is ``min_size`` unless its long side would
    exceed ``max_size`` (torchvision's detection transform rule)."""
    fit = min(min_size / min(width, height), max_size / max(width, height))
    return max(1, round(width * fit)), max(1, round(height * fit))


def resize_image(image: np.ndarray, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Resize to ``size`` (W, H) (OpenCV, area interpolation when shrinking) → (image, the (2, 3)
    affine from the original's pixels to the resized one's, pixel-centre convention)."""
    height, width = image.shape[:2]
    sx, sy = size[0] / width, size[1] / height
    shrink = sx < 1 or sy < 1
    resized = cv2.resize(image, size, interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)
    affine = np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5]])
    return resized, affine


def apply_affine(affine: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points (..., 2) through a (2, 3) affine → (..., 2)."""
    points = np.asarray(points, dtype=float)
    return points @ affine[:, :2].T + affine[:, 2]


def invert_affine(affine: np.ndarray) -> np.ndarray:
    """The inverse of a (2, 3) affine (OpenCV's :func:`cv2.invertAffineTransform`)."""
    return cv2.invertAffineTransform(np.asarray(affine, dtype=np.float64))


def warp_crop(image: np.ndarray, affine: np.ndarray, output_size: tuple[int, int]) -> np.ndarray:
    """Sample the crop (H, W, C) from ``image`` (h, w, C) with bilinear interpolation; outside the
    image is mid-grey."""
    return cv2.warpAffine(
        image,
        np.asarray(affine, dtype=np.float64),
        (int(output_size[0]), int(output_size[1])),
        flags=cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=(127, 127, 127),
    )


def image_to_tensor_layout(image_bgr: np.ndarray) -> np.ndarray:
    """A BGR uint8 image (H, W, 3) → RGB float32 (3, H, W) in [0, 1], the networks' input layout."""
    rgb = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2RGB)
    return np.ascontiguousarray(rgb.transpose(2, 0, 1), dtype=np.float32) / 255.0
