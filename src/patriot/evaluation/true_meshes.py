"""The outline refinement fitted with each aircraft's own mesh: what it would reach if the model
it fits were the airframe in the images (a rendered clip's perturbed airframes, recorded in its
truth), beside the type's nominal mesh that a deployed system fits.

A pipeline's poses carry tracker ids, not truth ids, so :class:`TrueMeshes` gives a pose the
mesh of the true aircraft of its class nearest to it (within ``gate_m``) at the time step being
processed; :class:`FrameFollowingPipeline` wraps a pipeline so the source knows that step. Where no true
aircraft is near, or the nearest has no recorded airframe, the nominal mesh is fitted.
"""

from __future__ import annotations

import math
from typing import Any

from patriot.data.rendered import RenderedDataset
from patriot.geometry.outline import OutlineModel, mesh_edge_points
from patriot.pipelines.outline import nominal_model
from patriot.records import DeckPose
from patriot.synth.meshes import asset_mesh
from patriot.synth.meshes.airframe import Airframe


def airframe_from_record(record: dict[str, Any]) -> Airframe:
    """The :class:`Airframe` of a truth.jsonl ``airframe`` record (stores as a tuple)."""
    return Airframe(**{**record, "stores": tuple(record.get("stores") or ())})


class TrueMeshes:
    """An outline-model source (:data:`patriot.pipelines.outline.ModelSource`): the mesh of the
    true aircraft nearest the pose at the current frame (:attr:`frame`, set by
    :class:`FrameFollowingPipeline`)."""

    def __init__(self, dataset: RenderedDataset, gate_m: float = 5.0) -> None:
        self.truth = dataset.truth
        self.gate_m = gate_m
        self.frame: int | None = None
        self._cache: dict[tuple[str, str], OutlineModel] = {}

    def nearest(self, pose: DeckPose) -> DeckPose | None:
        """The true pose of the same class nearest ``pose`` at :attr:`frame`, within the gate."""
        record = self.truth.get(self.frame) if self.frame is not None else None
        if record is None:
            return None
        same = [t for t in record.assets if t.class_name == pose.class_name]
        if not same:
            return None
        best = min(same, key=lambda t: math.hypot(t.x - pose.x, t.y - pose.y))
        return best if math.hypot(best.x - pose.x, best.y - pose.y) <= self.gate_m else None

    def __call__(self, pose: DeckPose, wings: str) -> OutlineModel:
        true = self.nearest(pose)
        if true is None or not true.airframe:
            return nominal_model(pose, wings)
        airframe = airframe_from_record(true.airframe)
        key = (true.id, wings)  # an aircraft keeps its airframe through a clip
        if key not in self._cache:
            triangles = asset_mesh(pose.class_name, wings, None, airframe).positions.astype(float)
            triangles = triangles.reshape(-1, 3, 3)
            self._cache[key] = OutlineModel(triangles, mesh_edge_points(triangles))
        return self._cache[key]


class FrameFollowingPipeline:
    """A pipeline that tells ``meshes`` each time step's frame before running ``pipeline`` on it;
    every other attribute is the wrapped pipeline's."""

    def __init__(self, pipeline: Any, meshes: TrueMeshes) -> None:
        self._pipeline = pipeline
        self._meshes = meshes

    def process(self, frame_set: Any, *args: Any, **kwargs: Any) -> Any:
        self._meshes.frame = int(frame_set.frame)
        return self._pipeline.process(frame_set, *args, **kwargs)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._pipeline, name)
