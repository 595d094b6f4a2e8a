"""How much a fused person pose's time step says for a person there rather than clutter.

A person standing on the deck is seen by every camera that views that deck point with enough
pixels for the detector; a fixed feature the detector takes for a person (a deck-edge light, a
stretch of marking in haze) looks like a person from one camera's angle and range only. So the
step's evidence for a candidate at deck point (x, y) is a log-likelihood ratio, person against
clutter, in nats, summed over the cameras:

- each camera whose box is in the fused pose adds the log-odds of its box's score,
  ``logit(s)`` (SciPy's ``special.logit``; the detector's score taken as the probability that
  the box is a person, so ``logit(s)`` is the ratio of the two likelihoods at even odds): a box
  at 0.9 adds 2.2, one at 0.45 (the stern lights in the aft camera) −0.2;
- each camera that views the point well and has no person box near it adds
  ``log(1 − P_D)``, ``P_D`` the detector's recall for a person at least ``min_height_px``
  tall (``detection_probability``): the miss a real person would seldom give and a camera-specific
  artefact always gives. A camera views the point well where an upright body there
  (:data:`~patriot.geometry.ground_point.PERSON_HEIGHT_M` tall) projects inside its image with
  its foot and head, in front of it, at least ``min_height_px`` tall
  (:func:`patriot.geometry.person_height.expected_person_height_px`, OpenCV's projection), and the
  lines of sight to its foot and head clear the island (:func:`patriot.geometry.occlusion.
  segments_blocked` on the renderer's island mesh) and the time step's aircraft (each at its
  fused pose, its type's mesh with its wings: a crew member behind an aircraft or under its wing
  is hidden there, not missed). A box is near when its foot point (bottom centre) lies within
  ``near_heights`` expected body heights of the projected foot: a box there that the height check
  dropped, or whose foot ray placed it a little off, is no miss. Vehicles are not occluders
  here (their heading is fitted after this step).

``P_D`` = 0.88 is the people detector's recall in that sense on the validation renders: of the
camera frames that view a truth person at least 10 px tall, those with a person box near him,
454 of 515 (the suite's renders at 960×540, 146 of 168, ``person_views`` of
``benchmarks/results/people_ghosts.json``; the two crew renders at 1920×1080, 308 of 347,
``benchmarks/results/people_step_blame.json``); 10 px is the smallest bin the crew renders fill,
found 20 of 20 (a miss costs 2.1 nats). Which cue, and why this one: a fixed artefact is seen by
one camera, at one angle; the deck's painted lines are everywhere a person may stand, so a foot
point on a marking says nothing; a stationary candidate is what a crew member waiting by an
aircraft is too. On the validation ghost streams (:mod:`patriot.evaluation.ghost_crew`: one-frame
boxes where several cameras look) the misses cut the ghosts of the shipped rule from 0.38 a step
(box scores alone) to 0.057 (``benchmarks/person_evidence_streams.py``); on the renders the box
scores' log-odds alone already hold the suite's ghosts to none.

The evidence goes on the fused pose as ``birth_evidence``; a tentative person track sums it over
its last steps (:class:`patriot.tracking.lifecycle.Lifecycle`'s ``confirm_evidence``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy.special import logit

from patriot.assets import aircraft_classes
from patriot.errors import PatriotError
from patriot.geometry.camera import Camera, in_image, project_points
from patriot.geometry.ground_point import PERSON_HEIGHT_M
from patriot.geometry.occlusion import segments_blocked
from patriot.geometry.person_height import expected_person_height_px
from patriot.geometry.pose import planar_pose_to_deck
from patriot.pipelines.outline import outline_model
from patriot.records import DeckPose

SCORE_CLIP = 1e-3  # a score of 0 or 1 would be infinite evidence: clipped to [1e-3, 1 - 1e-3]


@dataclass(frozen=True)
class PersonEvidenceConfig:
    """The evidence's settings: ``detection_probability`` (P_D, in (0, 1)) of a person a camera
    views at least ``min_height_px`` tall; ``near_heights``: how near a box's foot point, in
    expected body heights, counts as a box on the point; ``deck``: the deck whose island occludes;
    ``aircraft_occlude``: whether the time step's aircraft hide the people behind them too."""

    detection_probability: float = 0.88
    min_height_px: float = 10.0
    near_heights: float = 1.0
    deck: str = "nimitz"
    aircraft_occlude: bool = True

    def __post_init__(self) -> None:
        if not 0.0 < self.detection_probability < 1.0:
            raise PatriotError("person evidence: detection_probability must be in (0, 1)")
        if not (math.isfinite(self.min_height_px) and self.min_height_px > 0 and self.near_heights > 0):
            raise PatriotError("person evidence: min_height_px and near_heights must be > 0")

    @property
    def miss_nats(self) -> float:
        """What one camera's miss adds, nats: ``log(1 − P_D)`` (< 0)."""
        return math.log1p(-self.detection_probability)


@cache
def island_triangles(deck: str) -> np.ndarray:
    """(t, 3, 3) triangles of the deck's island, metres (the renderer's mesh)."""
    from patriot.assets import load_deck
    from patriot.synth.meshes.ship import island_mesh

    return island_mesh(load_deck(deck)).positions.reshape(-1, 3, 3).astype(float)


def aircraft_occluders(poses: list[DeckPose]) -> list[np.ndarray]:
    """(t, 3, 3) deck triangles, metres, of each aircraft pose with a heading: its type's mesh
    with its ``wings`` (spread where unknown) at its pose."""
    types = set(aircraft_classes())
    occluders = []
    for pose in poses:
        if pose.class_name not in types or pose.yaw_deg is None:
            continue
        wings = pose.wings if pose.wings in ("spread", "folded") else "spread"
        mesh = outline_model(pose.class_name, wings).triangles  # the renderer's mesh, cached there
        placed = planar_pose_to_deck(mesh.reshape(-1, 3), pose.x, pose.y, math.radians(pose.yaw_deg))
        occluders.append(placed.reshape(-1, 3, 3))
    return occluders


@dataclass(frozen=True)
class CameraView:
    """How one camera sees an upright person standing at a deck point: ``foot_px`` (2,) the foot's
    pixel, ``height_px`` the body's expected image height (NaN: not in front of it), ``viewed``
    whether it views the point well (module doc)."""

    foot_px: np.ndarray
    height_px: float
    viewed: bool


def camera_views(
    camera: Camera, xy: np.ndarray, config: PersonEvidenceConfig, occluders: Sequence[np.ndarray] = ()
) -> list[CameraView]:
    """For deck points ``xy`` (n, 2) metres: how ``camera`` sees a person standing at each, the
    island and ``occluders`` ((t, 3, 3) deck triangles each, :func:`aircraft_occluders`) in the way."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    n = len(xy)
    if n == 0:
        return []
    foot = np.column_stack([xy, np.zeros(n)])
    head = np.column_stack([xy, np.full(n, PERSON_HEIGHT_M)])
    pixels, depth = project_points(camera, np.concatenate([foot, head]))
    inside = in_image(camera, pixels, depth).reshape(2, n).all(axis=0)
    height = expected_person_height_px(camera, pixels[:n])
    clear = ~segments_blocked(camera.center, foot, island_triangles(config.deck))
    clear &= ~segments_blocked(camera.center, head, island_triangles(config.deck))
    tall = np.nan_to_num(height, nan=0.0) >= config.min_height_px
    viewed = inside & clear & tall
    for triangles in occluders:  # one at a time: each mesh's bounding box skips the far segments
        tested = np.flatnonzero(viewed)
        if not len(tested):
            break
        hidden = segments_blocked(camera.center, foot[tested], triangles)
        hidden |= segments_blocked(camera.center, head[tested], triangles)
        viewed[tested[hidden]] = False
    return [CameraView(pixels[i], float(height[i]), bool(viewed[i])) for i in range(n)]


def box_near(boxes: np.ndarray, view: CameraView, near_heights: float) -> bool:
    """Whether a box of ``boxes`` (m, 4) [x0, y0, x1, y1] px has its foot point within
    ``near_heights`` × the view's expected height of the view's foot pixel."""
    boxes = np.asarray(boxes, dtype=float).reshape(-1, 4)
    if not len(boxes):
        return False
    feet = np.column_stack([(boxes[:, 0] + boxes[:, 2]) / 2.0, boxes[:, 3]])
    return bool(np.any(np.hypot(*(feet - view.foot_px).T) <= near_heights * max(view.height_px, 1.0)))


def add_birth_evidence(
    fused: list[DeckPose],
    members: dict[tuple[str | None, str], DeckPose],
    person_boxes: dict[str, np.ndarray],
    cameras: dict[str, Camera],
    config: PersonEvidenceConfig,
    aircraft: Sequence[DeckPose] = (),
) -> None:
    """Set ``birth_evidence`` (nats, module doc) on each fused person pose of ``fused``.

    members: the camera poses by (camera, id) (a fused pose's ``cameras`` and ``member_ids``);
    person_boxes: every person box of the step per camera, (m, 4) px, the height
    check's rejects too; cameras: the step's cameras by name; aircraft: the step's aircraft poses
    (occluders, :func:`aircraft_occluders`)."""
    people = [p for p in fused if p.class_name == "person"]
    if not people:
        return
    xy = np.array([[p.x, p.y] for p in people])
    occluders = aircraft_occluders(list(aircraft)) if config.aircraft_occlude else []
    views = {name: camera_views(camera, xy, config, occluders) for name, camera in cameras.items()}
    for index, pose in enumerate(people):
        scores = {}
        for key in zip(pose.cameras, pose.member_ids, strict=True):
            scores[key[0]] = max(scores.get(key[0], 0.0), float(members[key].confidence))
        clipped = np.clip(list(scores.values()), SCORE_CLIP, 1.0 - SCORE_CLIP)
        nats = float(np.sum(logit(clipped)))
        for name, camera_view in views.items():
            view = camera_view[index]
            if name in scores or not view.viewed:
                continue
            if not box_near(person_boxes.get(name, np.zeros((0, 4))), view, config.near_heights):
                nats += config.miss_nats
        pose.birth_evidence = round(nats, 4)
