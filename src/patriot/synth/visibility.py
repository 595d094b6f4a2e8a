"""Labels from a rendered image: keypoint visibility by a depth test, boxes from the id image.

All pixel coordinates follow SPEC 1 (pixel (0, 0) is the centre of the top-left pixel), so a box
around pixel columns c0…c1 runs from c0 − 0.5 to c1 + 0.5.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from patriot.geometry.camera import Camera, in_image, project_points

# A keypoint counts as visible when the nearest rendered surface at its pixel is no more than this
# much nearer than the keypoint itself: metres + fraction of the distance (thin parts, tyre treads).
TOLERANCE_M = 0.2
TOLERANCE_RELATIVE = 0.002

NOT_IN_IMAGE, OCCLUDED, VISIBLE = 0, 1, 2


def keypoint_labels(
    camera: Camera,
    points_deck: np.ndarray,
    depth: np.ndarray,
    tolerance_m: float = TOLERANCE_M,
    tolerance_relative: float = TOLERANCE_RELATIVE,
) -> tuple[np.ndarray, np.ndarray]:
    """Project (k, 3) deck points; return pixels (k, 2) and visibility (k,) in {0, 1, 2}.

    v = 0 outside the image or behind the camera, 1 when the rendered ``depth`` (H, W) (camera z,
    metres) shows a surface in front of the point (island, another asset, its own body), 2 visible.
    The depth test takes the farthest surface among the 2 × 2 pixels around the sub-pixel point, so
    a point on a silhouette edge is visible when any neighbouring pixel sees it.
    """
    pixels, z = project_points(camera, points_deck)
    visibility = np.zeros(len(pixels), dtype=np.int64)
    inside = in_image(camera, pixels, z)
    if not inside.any():
        return pixels, visibility
    height, width = depth.shape
    u, v = pixels[inside, 0], pixels[inside, 1]
    u0 = np.clip(np.floor(u).astype(int), 0, width - 1)
    v0 = np.clip(np.floor(v).astype(int), 0, height - 1)
    u1, v1 = np.clip(u0 + 1, 0, width - 1), np.clip(v0 + 1, 0, height - 1)
    farthest = np.max(np.stack([depth[v0, u0], depth[v0, u1], depth[v1, u0], depth[v1, u1]]), axis=0)
    z_in = z[inside]
    seen = farthest >= z_in - (tolerance_m + tolerance_relative * z_in)
    visibility[inside] = np.where(seen, VISIBLE, OCCLUDED)
    return pixels, visibility


@dataclass(frozen=True)
class Box:
    """An axis-aligned box in pixels, SPEC 1 convention: (x0, y0) top-left edge, (x1, y1) bottom-right."""

    x0: float
    y0: float
    x1: float
    y1: float

    def xywh(self) -> list[float]:
        """COCO's [x, y, width, height]."""
        return [self.x0, self.y0, self.x1 - self.x0, self.y1 - self.y0]


def visible_boxes(instance_id: np.ndarray, ids: list[int]) -> dict[int, tuple[Box, int]]:
    """For each id present in the (H, W) id image: its visible box and pixel count.

    Only pixels with an id of at least min(ids) are looked at (the ship and sea are most of the
    image), then ``scipy.ndimage.find_objects`` boxes all ids in one pass over that window.
    """
    wanted = [i for i in ids if i > 0]
    if not wanted:
        return {}
    low, high = min(wanted), max(wanted)
    rows = np.flatnonzero((instance_id >= low).any(axis=1))
    if len(rows) == 0:
        return {}
    window = instance_id[rows[0] : rows[-1] + 1]
    cols = np.flatnonzero((window >= low).any(axis=0))
    window = window[:, cols[0] : cols[-1] + 1]
    r0, c0 = int(rows[0]), int(cols[0])
    labels = np.where(window >= low, window - (low - 1), 0)
    counts = np.bincount(labels.ravel(), minlength=high - low + 2)
    slices = ndimage.find_objects(labels, max_label=high - low + 1)
    boxes = {}
    for i in wanted:
        found = slices[i - low]
        if found is None or counts[i - low + 1] == 0:
            continue
        rs, cs = found
        box = Box(c0 + cs.start - 0.5, r0 + rs.start - 0.5, c0 + cs.stop - 0.5, r0 + rs.stop - 0.5)
        boxes[i] = (box, int(counts[i - low + 1]))
    return boxes


def amodal_box(camera: Camera, vertices_deck: np.ndarray) -> Box | None:
    """The box of the whole projected mesh (occluded parts included), clipped to the image.

    The projected triangles lie within their projected vertices' box (for vertices in front of the
    camera), so the vertices suffice. None when nothing of it falls in the image.
    """
    pixels, z = project_points(camera, vertices_deck)
    front = z > 0
    if not front.any():
        return None
    pixels = pixels[front]
    x0, y0 = np.maximum(pixels.min(axis=0), -0.5)
    x1 = min(float(pixels[:, 0].max()), camera.width - 0.5)
    y1 = min(float(pixels[:, 1].max()), camera.height - 0.5)
    if x1 <= x0 or y1 <= y0:
        return None
    return Box(float(x0), float(y0), x1, y1)
