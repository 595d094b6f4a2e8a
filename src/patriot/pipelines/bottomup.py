"""The bottom-up pipelines (SPEC 5 ``higherhrnet``, ``pifpaf``): each camera's whole frame through
one network pass — no detector, so the cost does not grow with the aircraft in view — decoded into
aircraft instances (:func:`patriot.models.higherhrnet.decode_higherhrnet`: heatmaps grouped by
associative-embedding tags; :func:`patriot.models.pifpaf.decode_pifpaf`: CIF seeds grown along
the CAF), each instance a :class:`~patriot.records.Keypoints` set in image pixels, then
:func:`patriot.pipelines.solving.solve_keypoint_sets` (solver and cross-camera fusion) and the
outline refinement (:mod:`patriot.pipelines.outline`, unless built with ``outline=False``).

Frames are resized to the network's input size (OpenCV, :func:`patriot.data.crops.resize_image`)
and the keypoints mapped back through the inverse affine; all cameras of a time step go through
the network in batches of ``batch_size``.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from patriot.assets import Deck, load_aircraft, load_deck
from patriot.choices import (
    DEFAULT_GROUPING,
    DEFAULT_SOLVER,
    FROM_CHECKPOINT,
    GROUPINGS,
    FromCheckpoint,
    Grouping,
    Solver,
)
from patriot.data.crops import apply_affine, image_to_tensor_layout, invert_affine, resize_image
from patriot.data.rendered import FrameSet
from patriot.devices import pick_device
from patriot.errors import PatriotError
from patriot.geometry.camera import Camera
from patriot.models.higherhrnet import decode_higherhrnet
from patriot.models.instance_selection import SelectionOptions, check_selection
from patriot.models.pifpaf import Instances, decode_pifpaf
from patriot.pipelines.base import FrameEstimate
from patriot.pipelines.deck_grouping import (
    WING_MODELS,
    GroupingOptions,
    candidates_from_instances,
    group_across_cameras,
)
from patriot.pipelines.outline import OutlineConfig, OutlineRefiner, outline_refiner
from patriot.pipelines.solving import estimate_from_keypoints
from patriot.pipelines.topdown import load_network
from patriot.pipelines.weights import weights_dir
from patriot.records import DeckPose, Keypoints
from patriot.runtime import Runtime

DECODERS: dict[str, Callable[..., Instances]] = {"higherhrnet": decode_higherhrnet, "pifpaf": decode_pifpaf}


def train_command(name: str) -> str:
    return f"patriot train {name} --data DIR --out runs/{name}.pt --export src/patriot/weights/{name}.pt"


class BottomUpPipeline:
    """Whole frames → instances → keypoint sets → solver. ``min_keypoint_confidence`` zeroes weaker
    keypoints; sets with fewer than ``min_keypoints`` left are dropped. ``selection``: which
    decoded instances are kept (:mod:`patriot.models.instance_selection`: instance
    score, minimum keypoints, NMS over the classes, a cap; by default the checkpoint's, whose
    ``min_score`` validation chose; None: every decoded instance). ``track_seeds``: solve the
    sets that match the tracker's predicted poses from those poses (no RANSAC seed, the track's
    wing model first; :func:`patriot.pipelines.solving.solve_keypoint_sets`), which keeps the
    solver's cost from growing with the aircraft in view as the closed-form seeds do.
    ``grouping``: "deck" (the default) pools each camera's decoded keypoints of a class, whatever
    instance they came in, and groups them by the aircraft model on the deck
    (:mod:`patriot.pipelines.deck_grouping`: weighed in every camera, the tracker's predicted
    poses tried too, only poses standing on ``deck``, default the SPEC's ship; a CPU-trained
    network's association is far weaker than its keypoints, README); "network" keeps the
    decoder's instances (CAF / tags, then ``selection``)."""

    needs_images = True

    def __init__(
        self,
        name: str,
        model: torch.nn.Module,
        config: Any,
        *,
        device: torch.device | str = "cpu",
        solver: Solver = DEFAULT_SOLVER,
        min_keypoint_confidence: float = 0.2,
        min_keypoints: int = 4,
        batch_size: int = 8,
        track_seeds: bool = True,
        outline: OutlineRefiner | None = None,
        selection: SelectionOptions | FromCheckpoint | None = FROM_CHECKPOINT,
        grouping: Grouping = DEFAULT_GROUPING,
        grouping_options: GroupingOptions | None = None,
        deck: Deck | None = None,
    ):
        if name not in DECODERS:
            raise ValueError(f"bottom-up pipeline must be one of {tuple(DECODERS)}, got {name!r}")
        if grouping not in GROUPINGS:
            raise PatriotError(f"grouping must be one of {', '.join(GROUPINGS)}, got {grouping!r}")
        check_selection(selection)
        self.name, self.model, self.config = name, model.eval(), config
        self.device = torch.device(device)
        self.solver = solver
        self.min_keypoint_confidence, self.min_keypoints = min_keypoint_confidence, min_keypoints
        self.batch_size = batch_size
        self.uses_track_hints = track_seeds  # the runner then passes the tracker's predictions
        self.outline = outline  # refines the fused poses against the images (pipelines/outline.py)
        self.grouping, self.grouping_options = grouping, grouping_options or GroupingOptions()
        self.deck = deck or load_deck()  # where the deck grouping's aircraft can stand
        # the deck grouping pools the decoder's raw instances: no selection before it
        self.decode_options: dict[str, Any] = {"selection": selection if grouping == "network" else None}

    def keypoints(
        self,
        images: dict[str, np.ndarray],
        cameras: dict[str, Camera] | None = None,
        hints: list[DeckPose] | None = None,
    ) -> tuple[list[Keypoints], dict[str, float]]:
        """Each camera's image (BGR uint8 (H, W, 3)) → keypoint sets in image pixels, and the
        stage seconds ("network", "decoding", "grouping"); ``cameras`` (by name) for the deck
        grouping, ``hints`` (the tracker's predicted poses) for it to try."""
        if self.grouping == "deck" and (cameras is None or set(images) - set(cameras)):
            raise ValueError("the deck grouping needs every image's camera")
        decoded, stages = self.decoded_sets(images)
        start = time.perf_counter()
        sets = self.grouped_sets(decoded, cameras, hints)
        return sets, {**stages, "grouping": time.perf_counter() - start}

    def grouped_sets(
        self,
        decoded: dict[str, list[Keypoints]],
        cameras: dict[str, Camera] | None,
        hints: list[DeckPose] | None = None,
    ) -> list[Keypoints]:
        """Each camera's decoded sets (by camera name) → the sets the pipeline solves: the
        decoder's own (network grouping) or regrouped on the deck (``hints``: the tracker's
        predicted poses, for the deck grouping to try)."""
        if self.grouping == "network":
            return [k for name in sorted(decoded) for k in decoded[name]]
        return self._deck_sets(decoded, cameras, hints)

    @torch.no_grad()
    def decoded_sets(
        self, images: dict[str, np.ndarray]
    ) -> tuple[dict[str, list[Keypoints]], dict[str, float]]:
        """Each camera's image → its decoded instances as keypoint sets in image pixels (by
        camera name), and the seconds of the network pass and of decoding."""
        names = sorted(images)
        network_s = decode_s = 0.0
        sets: dict[str, list[Keypoints]] = {}
        for first in range(0, len(names), self.batch_size):
            chunk = names[first : first + self.batch_size]
            start = time.perf_counter()
            resized = [resize_image(images[name], tuple(self.config.input_size)) for name in chunk]
            batch = torch.from_numpy(np.stack([image_to_tensor_layout(image) for image, _ in resized]))
            outputs = self.model(batch.to(self.device))
            decoded = time.perf_counter()
            network_s += decoded - start
            for i, (camera, (_, affine)) in enumerate(zip(chunk, resized, strict=True)):
                instances = DECODERS[self.name](outputs, i, self.config, **self.decode_options)
                image_size = images[camera].shape[1::-1]
                sets[camera] = self._keypoint_sets(camera, instances, invert_affine(affine), image_size)
            decode_s += time.perf_counter() - decoded
        return sets, {"network": network_s, "decoding": decode_s}

    def _keypoint_sets(
        self, camera: str, instances: Instances, to_image: np.ndarray, image_size: tuple[int, int]
    ) -> list[Keypoints]:
        """Decoded instances (network input px) → keypoint sets in the image (``image_size``:
        width, height px). A keypoint under the confidence floor, or decoded outside the image
        (in the resize's padding, where a field's vectors may point, or past the frame's edge),
        is dropped (confidence 0): nothing there was seen."""
        out = []
        limit = np.asarray(image_size, dtype=float) - 0.5
        for index, (class_name, xy, conf) in enumerate(
            zip(instances.classes, instances.keypoints, instances.confidence, strict=True)
        ):
            conf = np.where(conf >= self.min_keypoint_confidence, conf, 0.0)
            image_xy = np.zeros_like(xy)
            kept = conf > 0
            image_xy[kept] = apply_affine(to_image, xy[kept])
            inside = ((image_xy >= -0.5) & (image_xy <= limit)).all(axis=1)
            conf = np.where(inside, conf, 0.0)
            found = conf > 0
            if found.sum() < self.min_keypoints:
                continue
            image_xy[~found] = 0.0
            box = np.concatenate([image_xy[found].min(axis=0), image_xy[found].max(axis=0)])
            out.append(Keypoints(camera, class_name, image_xy, conf, f"{camera}#{index}", box))
        return out

    def _deck_sets(
        self,
        decoded: dict[str, list[Keypoints]],
        cameras: dict[str, Camera],
        hints: list[DeckPose] | None = None,
    ) -> list[Keypoints]:
        """The cameras' decoded sets (image px, by camera name) regrouped by class on the deck
        (:func:`patriot.pipelines.deck_grouping.group_across_cameras`; each camera alone unless
        ``across_cameras``), a set per aircraft found and camera that sees it; ``hints``: the
        tracker's predicted poses, tried as poses of their class (``seed_from_tracks``)."""
        options = self.grouping_options
        pools: dict[tuple[str, str], list[Keypoints]] = defaultdict(list)  # (camera, class) → sets
        for name, sets in decoded.items():
            for k in sets:
                pools[(name, k.class_name)].append(k)
        out = []
        for class_name in sorted({c for _, c in pools}):
            candidates = {
                name: candidates_from_instances(
                    np.stack([k.xy for k in sets]), np.stack([k.confidence for k in sets])
                )
                for (name, c), sets in sorted(pools.items())
                if c == class_name
            }
            aircraft = load_aircraft(class_name)
            models = {wings: aircraft.points(wings) for wings in WING_MODELS}
            seeds = [
                (h.x, h.y, math.radians(h.yaw_deg))
                for h in hints or []
                if options.seed_from_tracks and h.class_name == class_name and h.yaw_deg is not None
            ]
            groups = [candidates] if options.across_cameras else [{n: c} for n, c in candidates.items()]
            for group in groups:
                views = {n: cameras[n] for n in group}
                found = group_across_cameras(
                    views, group, models, options, np.array(seeds).reshape(-1, 3), self.deck
                )
                for n, plane in enumerate(found):
                    for name, view in plane.views.items():
                        seen = view.confidence > 0
                        box = np.concatenate([view.xy[seen].min(axis=0), view.xy[seen].max(axis=0)])
                        instance = f"{name}#{class_name}.{n}"
                        out.append(Keypoints(name, class_name, view.xy, view.confidence, instance, box))
        return out

    def process(
        self,
        frame_set: FrameSet,
        cameras: dict[str, Camera],
        images: dict[str, np.ndarray] | None,
        hints: list[DeckPose] | None = None,
    ) -> FrameEstimate:
        """One time step; ``hints``: the tracker's predicted poses (solver seeds, with ``track_seeds``)."""
        if images is None:
            raise ValueError(f"the {self.name} pipeline needs the camera images")
        priors = hints if self.uses_track_hints else None
        keypoint_sets, stages = self.keypoints(images, cameras, priors)
        return estimate_from_keypoints(
            frame_set,
            cameras,
            keypoint_sets,
            self.solver,
            stages,
            priors=priors,
            images=images,
            outline=self.outline,
        )


def build_bottomup_pipeline(
    name: str,
    *,
    solver: Solver = DEFAULT_SOLVER,
    checkpoint: str | Path | None = None,
    device: str = "auto",
    outline: bool | OutlineConfig = True,
    selection: SelectionOptions | FromCheckpoint | None = FROM_CHECKPOINT,
    grouping: Grouping = DEFAULT_GROUPING,
    runtime: Runtime = "torch",
) -> BottomUpPipeline:
    """The ``name`` pipeline from ``checkpoint`` or the shipped ``weights/<name>.pt``; a missing
    file is a one-line error naming the `patriot train` command that makes it. ``outline``: refine
    the fused poses against the images (:mod:`patriot.pipelines.outline`); ``selection``: the
    instance selection, ``grouping``: the decoder's instances or the deck's (:class:`BottomUpPipeline`);
    ``runtime``: torch or ONNX Runtime (:mod:`patriot.runtime`)."""
    path = Path(checkpoint) if checkpoint is not None else weights_dir() / f"{name}.pt"
    if not path.is_file():
        raise PatriotError(f"no {name} weights at {path}; make them with `{train_command(name)}`")
    torch_device = pick_device(device) if runtime == "torch" else torch.device("cpu")
    model, saved = load_network(name, path, torch_device, runtime)
    refiner = outline_refiner(outline)
    return BottomUpPipeline(
        name,
        model,
        saved.model_config(),
        device=torch_device,
        solver=solver,
        outline=refiner,
        selection=selection,
        grouping=grouping,
    )
