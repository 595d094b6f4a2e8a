"""Vehicles' heading axes for a time step's fused poses, from the boxes behind each one.

After the ground stage has grouped a vehicle's camera poses across cameras and fused their
positions (:mod:`patriot.pipelines.ground_assets`), each fused vehicle gets the fit of
:func:`patriot.geometry.vehicle_heading.fit_vehicle_views` over every member's box at once, with
the convex hull of the class's mesh as its shape (:func:`vehicle_hull`: the renderer's mesh, as
the aircraft's outline refinement uses; a box is the extent of the projected body, which a plain
cuboid of the vehicle's length, width and height overstates where the body stands on wheels and
only a seat back reaches the full height, enough to turn the best fit's heading by tens of
degrees). Where
the fit tells the axis (:meth:`~patriot.geometry.vehicle_heading.CuboidFit.axis_known`, with
:class:`HeadingConfig`'s thresholds), the pose takes:

- ``yaw_deg``: the axis in (−90°, 90°] and ``yaw_axis`` True: the heading is known
  modulo 180° (a box is the same for either end in front); the tracker picks the end
  (:mod:`patriot.tracking.vehicle_front`);
- the fit's position and its (3, 3) covariance of (x, y, yaw) when ``position_from_fit`` (the
  joint fit of every camera's box, which knows the heading, against the fusion of per-camera
  positions each marginalised over it);
- ``axis_sigma_deg`` and ``axis_rival_gap``: the axis's σ and how much more
  its best rival axis costs (χ²).

Elsewhere the pose keeps ``yaw_deg`` None. The camera poses carry what the fit needs:
``box``, ``edges_seen`` (4 bools in box order) and ``edge_sigma_px``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy.spatial import ConvexHull

from patriot.geometry.camera import Camera
from patriot.geometry.ground_point import BoxEnds
from patriot.geometry.vehicle_heading import CuboidView, fit_vehicle_views
from patriot.records import DeckPose


@dataclass(frozen=True)
class HeadingConfig:
    """When a fitted axis counts as known: its σ at most ``max_axis_sigma_deg`` and its best rival
    axis at least ``min_rival_gap`` (χ² of the edges' σ) dearer; ``position_from_fit``: the pose
    takes the joint fit's position as well. ``enabled`` False: no headings (position only).

    The thresholds are chosen on the validation scenario ``benchmarks/scenarios/vehicles-towing.json``
    (``benchmarks/vehicle_heading.py``): of σ ∈ {2, 3, 5}° × gap ∈ {4, 9, 16}, the pair with the
    most tracked time steps within 1 m and 5°."""

    max_axis_sigma_deg: float = 5.0
    min_rival_gap: float = 4.0
    position_from_fit: bool = True
    enabled: bool = True


@lru_cache(maxsize=16)
def vehicle_hull(class_name: str) -> np.ndarray:
    """(n, 3) vertices, metres in the model frame, of the convex hull of the class's mesh
    (:func:`patriot.synth.meshes.asset_mesh`; scipy's ``ConvexHull``): the points whose projected
    extent is the vehicle's box. Read-only."""
    from patriot.synth.meshes import asset_mesh

    positions = np.unique(asset_mesh(class_name).positions.astype(float).reshape(-1, 3), axis=0)
    hull = positions[ConvexHull(positions).vertices]
    hull.setflags(write=False)
    return hull


def camera_views(
    pose: DeckPose, camera_poses: list[DeckPose], cameras: dict[str, Camera]
) -> list[CuboidView]:
    """The boxes behind fused ``pose`` (its ``cameras`` and ``member_ids``) as views."""
    by_key = {(p.camera, p.id): p for p in camera_poses}
    views = []
    for key in zip(pose.cameras, pose.member_ids, strict=True):
        member = by_key.get(key)
        if (
            member is None
            or member.edges_seen is None
            or member.box is None
            or member.edge_sigma_px is None
            or key[0] not in cameras
        ):
            continue
        views.append(
            CuboidView(
                cameras[key[0]],
                np.asarray(member.box, dtype=float),
                BoxEnds(*member.edges_seen),
                float(member.edge_sigma_px),
            )
        )
    return views


def add_vehicle_headings(
    fused: list[DeckPose],
    camera_poses: list[DeckPose],
    cameras: dict[str, Camera],
    classes: set[str] | frozenset[str] | dict[str, object],
    config: HeadingConfig | None = None,
) -> list[DeckPose]:
    """``fused`` with each vehicle (a pose of ``classes``) given its heading axis where its boxes
    tell it (module docstring); other poses unchanged."""
    config = config or HeadingConfig()
    if not config.enabled:
        return fused
    for pose in fused:
        if pose.class_name not in classes:
            continue
        views = camera_views(pose, camera_poses, cameras)
        fit = (
            fit_vehicle_views(views, vehicle_hull(pose.class_name), np.array([pose.x, pose.y]))
            if views
            else None
        )
        if fit is None or not fit.axis_known(config.max_axis_sigma_deg, config.min_rival_gap):
            continue
        pose.yaw_deg = math.degrees(fit.axis_rad)
        pose.yaw_axis = True
        pose.axis_sigma_deg = round(fit.axis_sigma_deg, 3)
        pose.axis_rival_gap = round(fit.rival_gap, 2) if math.isfinite(fit.rival_gap) else None
        covariance = np.array(
            pose.covariance if pose.covariance is not None else np.zeros((3, 3)), dtype=float
        )
        covariance[2, :] = covariance[:, 2] = 0.0
        covariance[2, 2] = fit.covariance[2, 2]
        if config.position_from_fit:
            pose.x, pose.y = float(fit.xy[0]), float(fit.xy[1])
            covariance = fit.covariance.copy()
        pose.covariance = covariance
    return fused
