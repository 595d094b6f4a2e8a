"""One instant rendered through several cameras and labelled (boxes, amodal boxes, COCO keypoint
triplets), and the renderer back ends by name: what a frame job runs (:mod:`patriot.synth.frames`)
and the dataset writer uses (:mod:`patriot.synth.dataset`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from patriot.errors import PatriotError
from patriot.geometry.camera import Camera
from patriot.records import DeckPose
from patriot.synth import coco
from patriot.synth.effects import apply_effects
from patriot.synth.gl_renderer import GLRenderer, RenderOutput
from patriot.synth.meshes import asset_mesh
from patriot.synth.meshes.airframe import airframe_keypoints
from patriot.synth.scenario import Effects, Environment, ScenarioAsset
from patriot.synth.scene import FIRST_ASSET_ID, asset_mesh_key, build_scene, pose_matrix
from patriot.synth.visibility import amodal_box, keypoint_labels, visible_boxes


@dataclass
class AssetLabel:
    """One asset's labels in one image (SPEC 1 pixels)."""

    asset: ScenarioAsset
    pose: DeckPose
    box: Any
    area: int
    amodal: Any
    keypoints: list[float]


@dataclass
class CameraView:
    """One camera's rendered image (after effects) and the labels of the assets visible in it."""

    camera: Camera
    image: np.ndarray
    labels: list[AssetLabel]
    render: RenderOutput | None = None


class FrameLabeller:
    """Renders one instant through several cameras and labels what each camera sees."""

    def __init__(self, renderer: GLRenderer) -> None:
        self.renderer = renderer
        self._vertices: dict[tuple[Any, ...], np.ndarray] = {}

    def _mesh_vertices(self, key: tuple[Any, ...]) -> np.ndarray:
        if key not in self._vertices:
            self._vertices[key] = np.unique(asset_mesh(*key).positions.astype(np.float64), axis=0)
        return self._vertices[key]

    def render(
        self,
        assets: Sequence[ScenarioAsset],
        poses: Sequence[DeckPose],
        environment: Environment,
        cameras: Sequence[Camera],
        effects: Effects,
        rngs: Sequence[np.random.Generator],
        deck: str = "nimitz",
        keep_render: bool = False,
    ) -> list[CameraView]:
        """Render and label; ``cameras`` are the cameras that *really* take the pictures (jittered)."""
        self.renderer.prepare(build_scene(assets, poses, environment, deck))
        keys = {asset_mesh_key(asset) for asset in assets}
        for key in [k for k in self._vertices if len(k) > 3 and k not in keys]:
            del self._vertices[key]  # a perturbed airframe no longer in the scene
        placed = []
        for asset, pose in zip(assets, poses, strict=True):
            model = pose_matrix(pose.x, pose.y, pose.yaw_deg or 0.0)
            vertices = self._mesh_vertices(asset_mesh_key(asset)) @ model[:3, :3].T + model[:3, 3]
            keypoints = None
            if asset.is_aircraft:
                true_points = airframe_keypoints(asset.class_name, asset.wings, asset.airframe)
                keypoints = true_points @ model[:3, :3].T + model[:3, 3]
            placed.append((asset, pose, vertices, keypoints))
        ids = [FIRST_ASSET_ID + i for i in range(len(assets))]
        views = []
        for camera, rng in zip(cameras, rngs, strict=True):
            output = self.renderer.render(camera)
            boxes = visible_boxes(output.instance_id, ids)
            labels = []
            for instance_id, (asset, pose, vertices, keypoints) in zip(ids, placed, strict=True):
                if instance_id not in boxes:
                    continue
                box, area = boxes[instance_id]
                triplets: list[float] = []
                if keypoints is not None:
                    pixels, visibility = keypoint_labels(camera, keypoints, output.depth)
                    triplets = coco.keypoint_triplets(pixels, visibility)
                labels.append(AssetLabel(asset, pose, box, area, amodal_box(camera, vertices), triplets))
            image = apply_effects(output.color, effects, rng)
            views.append(CameraView(camera, image, labels, output if keep_render else None))
        return views


RENDERERS = ("gl", "blender", "blender-fast")
# Cycles samples per pixel of each Blender back end (then OpenImageDenoise): "blender-fast" trades
# noise the denoiser mostly removes for about a third of the time, for photoreal training sets
BLENDER_SAMPLES = {"blender": 16, "blender-fast": 4}


def open_renderer(name: str, deck: str = "nimitz") -> Any:
    """A renderer back end by name (all take a Scene and return RenderOutput; context managers)."""
    if name == "gl":
        return GLRenderer(deck)
    if name in BLENDER_SAMPLES:
        from patriot.synth.blender_renderer import BlenderRenderer  # optional extra: imports bpy

        return BlenderRenderer(deck, samples=BLENDER_SAMPLES[name])
    raise PatriotError(f"--renderer must be one of {', '.join(RENDERERS)}, got {name!r}")
