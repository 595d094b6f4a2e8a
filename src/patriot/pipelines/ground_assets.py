"""People and vehicles on the deck: their boxes in each camera → one fused deck position each.

The aircraft pipelines find the deck crew and the tow tractors in the same detector pass as the
aircraft (the detector is trained on every asset class) or, for the oracle, in the labels' boxes.
This stage places them:

1. a person box whose top and bottom both show is kept only where its pixel height is a person's
   at the range its foot ray gives (``person_height``, :mod:`patriot.geometry.person_height`; the
   oracle's labelled boxes skip it);
2. each box gets a deck position in its camera (:mod:`patriot.geometry.ground_point`): a person
   from the foot and head rays of an upright body of :data:`~patriot.geometry.ground_point.
   PERSON_HEIGHT_M`, a vehicle from its cuboid fitted to the box (:data:`VEHICLE_SIZES`); the
   covariance follows from the box edges' σ (``edge_sigma_px``, or ``edge_sigma_fraction`` × the
   box height when larger: a detector's box edges are that loose);
3. a person whose head is in view also gets a jersey reading (:mod:`patriot.pipelines.jersey`)
   when the images are given;
4. one camera's two boxes on one asset (:func:`patriot.tracking.fusion.suppress_duplicates`) are
   cut to the most confident, then each class's camera poses are grouped across cameras on the deck
   (:func:`patriot.tracking.fusion.cluster_camera_poses`, ``person_gate_m`` / ``vehicle_gate_m``)
   and fused by their covariances (:func:`~patriot.tracking.fusion.fuse_cluster`); the fused
   person's ``role`` is the jersey colour its cameras' readings agree on most (their shares summed).
   Each fused person gets its ``birth_evidence``: the log-likelihood ratio, person against clutter,
   of its cameras' box scores and of the cameras that view its deck point well and found no
   person there (:mod:`patriot.pipelines.person_evidence`, ``person_evidence``); the person
   lifecycle of the people detector's boxes confirms tracks by it.

5. each fused vehicle gets its heading axis (yaw modulo 180°) where the cuboid fitted to all its
   boxes at once tells it (:mod:`patriot.pipelines.vehicle_heading`, ``heading``); the tracker
   picks the end in front from the motion (:mod:`patriot.tracking.vehicle_front`);

6. where the images are given, each fused vehicle's pose is refined by the outline fit with its
   own mesh (:mod:`patriot.pipelines.vehicle_outline`, ``vehicle_outline``; the aircraft of the
   time step and the other vehicles block the edges they cover), which also names its front where
   the fit tells it; the boxes' pose stands where no fit is trusted.

A person's facing does not show in a box: people are placed by position only (``yaw_deg`` None).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import torch
import torchvision

from patriot.assets import load_vehicle, vehicle_classes
from patriot.data.rendered import FrameSet
from patriot.geometry.camera import Camera
from patriot.geometry.ground_point import BoxEnds, GroundPoint, ends_inside_image, place_cuboid, place_upright
from patriot.geometry.person_height import PersonHeightGate
from patriot.pipelines.base import FrameEstimate
from patriot.pipelines.jersey import classify_jersey
from patriot.pipelines.person_evidence import PersonEvidenceConfig, add_birth_evidence
from patriot.pipelines.vehicle_heading import HeadingConfig, add_vehicle_headings
from patriot.pipelines.vehicle_outline import VehicleOutlineConfig, add_vehicle_outlines
from patriot.records import UNKNOWN_ROLE, DeckPose, Detections
from patriot.tracking.fusion import cluster_camera_poses, fuse_cluster, suppress_duplicates

PERSON_CLASS = "person"
# Support equipment with a cuboid model: (length along its front, width, height), metres, from
# assets/vehicles/ (the tow tractor about 3.7 × 1.9 × 1.3 m). The shipped detector finds tractors;
# the other classes come from labelled boxes (the oracle pipeline) until a detector learns them.
VEHICLE_SIZES: dict[str, tuple[float, float, float]] = {
    name: load_vehicle(name).size for name in vehicle_classes()
}
GROUND_CLASSES: tuple[str, ...] = (PERSON_CLASS, *VEHICLE_SIZES)


@dataclass
class GroundBox:
    """One person's or vehicle's box in one camera: ``box`` [x0, y0, x1, y1] px, ``confidence``
    in [0, 1], ``ends`` the edges that show the object's own extent (None: the edges inside the
    image) and ``source`` (a detection index or truth id, for the records)."""

    camera: str
    class_name: str
    box: np.ndarray
    confidence: float
    ends: BoxEnds | None = None
    source: str = ""


@dataclass(frozen=True)
class GroundConfig:
    """The placement's settings: box edge σ in pixels (``edge_sigma_px``, or ``edge_sigma_fraction``
    × the box height where larger), the fusion gates and duplicate radii in metres, and whether to
    read the jerseys (``roles``); ``heading``: when a vehicle's heading axis counts as known;
    ``vehicle_outline``: the vehicles' outline fit (``enabled`` False: the boxes' pose alone);
    ``person_height``: the height check of person boxes (None: none; on by default: on the
    validation crew renders it drops the boxes that would pull a person's track off, with no
    more ghosts, ``benchmarks/people_step_blame.py`` and ``benchmarks/people_ghosts.py``);
    ``person_evidence``: each fused person's ``birth_evidence``
    (:mod:`patriot.pipelines.person_evidence`; None: not set)."""

    edge_sigma_px: float = 1.0
    edge_sigma_fraction: float = 0.05
    person_gate_m: float = 2.0
    vehicle_gate_m: float = 3.0
    person_duplicate_m: float = 0.5
    vehicle_duplicate_m: float = 2.0
    roles: bool = True
    heading: HeadingConfig = field(default_factory=HeadingConfig)
    vehicle_outline: VehicleOutlineConfig = field(default_factory=VehicleOutlineConfig)
    person_height: PersonHeightGate | None = field(default_factory=PersonHeightGate)
    person_evidence: PersonEvidenceConfig | None = field(default_factory=PersonEvidenceConfig)


@dataclass
class GroundAssetPlacer:
    """Boxes of one time step → per-camera and fused :class:`DeckPose` s of people and vehicles."""

    config: GroundConfig = field(default_factory=GroundConfig)

    def place(self, box: GroundBox, camera: Camera) -> GroundPoint | None:
        """One box's deck position in its camera, or None (its ends not seen, its rays above the horizon)."""
        ends = box.ends or ends_inside_image(box.box, camera)
        sigma = self.edge_sigma(box)
        if box.class_name == PERSON_CLASS:
            return place_upright(camera, box.box, ends, edge_sigma_px=sigma)
        return place_cuboid(camera, box.box, VEHICLE_SIZES[box.class_name], ends, edge_sigma_px=sigma)

    def edge_sigma(self, box: GroundBox) -> float:
        """The σ of the box's edges, pixels: ``edge_sigma_px`` or ``edge_sigma_fraction`` × its height."""
        height = float(box.box[3] - box.box[1])
        return max(self.config.edge_sigma_px, self.config.edge_sigma_fraction * height)

    def camera_poses(
        self,
        boxes: list[GroundBox],
        cameras: dict[str, Camera],
        images: dict[str, np.ndarray] | None = None,
    ) -> list[DeckPose]:
        """Each placed box (a person box only where ``person_height``, when set, finds it
        plausible) as a pose with ``camera``, ``box`` and, for a person whose head shows in a given
        image, ``role`` and ``role_share``; for a vehicle, ``edges_seen`` and ``edge_sigma_px``
        (its heading fit's input)."""
        poses = []
        gate = self.config.person_height
        for box in boxes:
            camera = cameras[box.camera]
            if (
                gate is not None
                and box.class_name == PERSON_CLASS
                and not gate.plausible(camera, box.box, box.ends)
            ):
                continue
            point = self.place(box, camera)
            if point is None or not np.all(np.isfinite(point.covariance)):
                continue
            covariance = np.zeros((3, 3))
            covariance[:2, :2] = point.covariance
            covariance[2, 2] = np.inf
            reading = None
            ends = box.ends or ends_inside_image(box.box, camera)
            image = None if images is None else images.get(box.camera)
            if self.config.roles and box.class_name == PERSON_CLASS and ends.top and image is not None:
                reading = classify_jersey(image, box.box)
            vehicle = box.class_name in VEHICLE_SIZES
            poses.append(
                DeckPose(
                    id=box.source or f"{box.camera}#{len(poses)}",
                    class_name=box.class_name,
                    x=float(point.xy[0]),
                    y=float(point.xy[1]),
                    yaw_deg=None,
                    confidence=float(box.confidence),
                    covariance=covariance,
                    camera=box.camera,
                    box=tuple(round(float(v), 2) for v in box.box),
                    role=None if reading is None else reading.role,
                    role_share=None if reading is None else round(reading.share, 3),
                    edges_seen=tuple(bool(v) for v in ends.as_array()) if vehicle else None,
                    edge_sigma_px=self.edge_sigma(box) if vehicle else None,
                )
            )
        return poses

    def fuse(self, camera_poses: list[DeckPose]) -> tuple[list[DeckPose], list[DeckPose]]:
        """(fused poses, one per asset; the camera poses left after the duplicate cut)."""
        cfg = self.config
        radii = {
            name: cfg.person_duplicate_m if name == PERSON_CLASS else cfg.vehicle_duplicate_m
            for name in {p.class_name for p in camera_poses}
        }
        kept = [camera_poses[i] for i in suppress_duplicates(camera_poses, radii)] if camera_poses else []
        fused = []
        for class_name in sorted({p.class_name for p in kept}):
            members = [p for p in kept if p.class_name == class_name]
            gate = cfg.person_gate_m if class_name == PERSON_CLASS else cfg.vehicle_gate_m
            for cluster in cluster_camera_poses(members, gate_m=gate):
                group = [members[i] for i in cluster]
                pose = fuse_cluster(group)
                pose.id = ""  # the runner names fused poses
                if class_name == PERSON_CLASS and any(p.role is not None for p in group):
                    pose.role = fused_role(group)
                fused.append(pose)
        return fused, kept

    def __call__(
        self,
        boxes: list[GroundBox],
        cameras: dict[str, Camera],
        images: dict[str, np.ndarray] | None = None,
        aircraft: Sequence[DeckPose] = (),
    ) -> tuple[list[DeckPose], list[DeckPose]]:
        """(fused poses, camera poses) of a time step's boxes; ``aircraft``: the step's aircraft
        poses (occluders of the person evidence)."""
        fused, kept = self.fuse(self.camera_poses(boxes, cameras, images))
        if self.config.person_evidence is not None:
            person_boxes = {
                name: np.array([b.box for b in boxes if b.camera == name and b.class_name == PERSON_CLASS])
                for name in cameras
            }
            members = {(p.camera, p.id): p for p in kept}
            add_birth_evidence(
                fused, members, person_boxes, cameras, self.config.person_evidence, list(aircraft)
            )
        return add_vehicle_headings(fused, kept, cameras, VEHICLE_SIZES, self.config.heading), kept


def fused_role(poses: list[DeckPose]) -> str:
    """The jersey colour the cameras' readings (``role``, weighed by ``role_share``)
    agree on most, ``"unknown"`` when none read one."""
    weights: dict[str, float] = {}
    for pose in poses:
        role = pose.role or UNKNOWN_ROLE
        if role != UNKNOWN_ROLE:
            weights[role] = weights.get(role, 0.0) + (
                1.0 if pose.role_share is None else float(pose.role_share)
            )
    return max(weights, key=lambda name: (weights[name], name)) if weights else UNKNOWN_ROLE


def ground_detections(detections: Detections, max_detections: int = 50, nms_iou: float = 0.5) -> Detections:
    """The people and vehicles among one camera's detections, best first, at most
    ``max_detections``, one class's overlapping boxes suppressed at ``nms_iou`` (torchvision's
    ``ops.batched_nms``)."""
    mask = np.array([c in GROUND_CLASSES for c in detections.class_names], dtype=bool)
    kept = detections[mask]
    if len(kept) > 1:
        labels = torch.tensor([GROUND_CLASSES.index(c) for c in kept.class_names])
        survivors = torchvision.ops.batched_nms(
            torch.from_numpy(kept.boxes).float(), torch.from_numpy(kept.confidence).float(), labels, nms_iou
        ).numpy()
        kept = kept[np.sort(survivors)]
    order = np.argsort(-kept.confidence, kind="stable")[:max_detections]
    return kept[order]


def boxes_from_detections(detections: dict[str, Detections]) -> list[GroundBox]:
    """Every camera's person and vehicle detections as :class:`GroundBox` es (ends: inside the image)."""
    return [
        GroundBox(
            name, found.class_names[i], found.boxes[i], float(found.confidence[i]), source=f"{name}#g{i}"
        )
        for name, found in sorted(detections.items())
        for i in range(len(found))
        if found.class_names[i] in GROUND_CLASSES
    ]


def boxes_from_truth(
    frame_set: FrameSet, cameras: dict[str, Camera], noise_px: float, rng: np.random.Generator
) -> list[GroundBox]:
    """The labelled person and vehicle boxes of a time step, each edge moved by N(0, noise_px²).
    An edge is seen when it lies inside the image and the visible box reaches the whole mesh's
    box there (within 1.5 px): where the two differ, an occluder cut it (the boxes' counterpart of
    the oracle's visible keypoints)."""
    boxes = []
    for truth in frame_set.boxes:
        if truth.class_name not in GROUND_CLASSES or truth.camera not in cameras:
            continue
        inside = ends_inside_image(truth.bbox, cameras[truth.camera]).as_array()
        whole = np.ones(4, dtype=bool) if truth.amodal is None else np.abs(truth.bbox - truth.amodal) <= 1.5
        seen = inside & whole
        box = truth.bbox + rng.normal(0.0, noise_px, 4)
        boxes.append(GroundBox(truth.camera, truth.class_name, box, 1.0, BoxEnds(*seen), truth.asset_id))
    return boxes


def add_ground_assets(
    estimate: FrameEstimate,
    placer: GroundAssetPlacer,
    boxes: list[GroundBox],
    cameras: dict[str, Camera],
    images: dict[str, np.ndarray] | None = None,
) -> FrameEstimate:
    """``estimate`` (a time step's aircraft) with the people and vehicles of ``boxes`` added to its
    poses and camera poses, the stage's time as ``stage_seconds["ground"]`` and, with ``images``,
    the vehicles refined by their outlines (the estimate's aircraft as occluders; its time as
    ``stage_seconds["vehicle_outline"]``)."""
    start = time.perf_counter()
    fused, camera_poses = placer(boxes, cameras, images, estimate.poses)
    estimate.stage_seconds["ground"] = time.perf_counter() - start
    if images and any(p.class_name in VEHICLE_SIZES for p in fused):
        every = add_vehicle_outlines(
            estimate.poses + fused,
            VEHICLE_SIZES,
            images,
            cameras,
            placer.config.vehicle_outline,
            estimate.stage_seconds,
            estimate.stage_counts,
        )
        fused = every[len(estimate.poses) :]
    estimate.poses.extend(fused)
    estimate.camera_poses.extend(camera_poses)
    return estimate
