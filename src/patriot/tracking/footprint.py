"""An aircraft's footprint on the deck: the oriented rectangle its type covers at a pose.

The rectangle is the type's ``length`` × ``span`` (``span_folded`` with the wings folded) from its
asset file (``assets/aircraft/<type>.json``), centred on the pose's reference point (the centre of
the wings-spread bounding box, SPEC 1) and turned by its heading. Two detections of one airframe
lie inside each other's footprints, while two aircraft never do: each stands on its own part of the
deck, wings and tails clear of the others at folded-wing spacing. Overlaps are computed by OpenCV
(``cv2.rotatedRectangleIntersection``).

>>> a = Footprint(100.0, 0.0, 0.0, 17.1, 12.3)
>>> round(footprint_overlap(a, Footprint(103.0, 0.0, 0.0, 17.1, 12.3)), 3)  # 14.1 / 17.1
0.825
>>> a.contains(108.0, 6.0), a.contains(109.0, 0.0)
(True, False)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from patriot.assets import aircraft_classes, load_aircraft


@dataclass(frozen=True)
class Footprint:
    """An oriented rectangle on the deck: centre (x, y) in metres, heading in degrees (the length
    along it), length and width in metres."""

    x: float
    y: float
    yaw_deg: float
    length: float
    width: float

    @property
    def area(self) -> float:
        """Square metres."""
        return self.length * self.width

    def rotated_rect(self, origin: tuple[float, float] = (0.0, 0.0)) -> tuple:
        """The rectangle as OpenCV's ((cx, cy), (w, h), angle°), centre relative to ``origin`` (m)."""
        return ((self.x - origin[0], self.y - origin[1]), (self.length, self.width), self.yaw_deg)

    def contains(self, x: float, y: float) -> bool:
        """Whether the deck point (x, y) m lies inside (on the edge counts)."""
        heading = math.radians(self.yaw_deg)
        dx, dy = x - self.x, y - self.y
        along = dx * math.cos(heading) + dy * math.sin(heading)
        across = -dx * math.sin(heading) + dy * math.cos(heading)
        return abs(along) <= self.length / 2 and abs(across) <= self.width / 2


def aircraft_footprint(
    class_name: str, wings: str | None, x: float, y: float, yaw_deg: float
) -> Footprint | None:
    """The footprint of an aircraft type at a pose (wings spread unless ``"folded"``), or None for a
    class that is not an aircraft type."""
    if class_name not in aircraft_classes():
        return None
    model = load_aircraft(class_name)
    span = float(model.raw.get("span_folded", model.span)) if wings == "folded" else model.span
    return Footprint(float(x), float(y), float(yaw_deg), model.length, span)


def footprint_overlap(a: Footprint, b: Footprint) -> float:
    """The area the two footprints share over the smaller one's area, in [0, 1]."""
    origin = (a.x, a.y)  # OpenCV works in float32: near the origin, centimetres stay exact
    kind, region = cv2.rotatedRectangleIntersection(a.rotated_rect(origin), b.rotated_rect(origin))
    if kind == cv2.INTERSECT_NONE or region is None or len(region) < 3:
        return 0.0
    hull = cv2.convexHull(np.asarray(region, dtype=np.float32))
    shared = float(cv2.contourArea(hull))
    return min(1.0, shared / min(a.area, b.area))
