"""What the two top-down pipelines (``hrnet``, ``encdec``) share: the shipped weights, the detector
stage (all cameras of a time step in one batch) and the crops around detected aircraft.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import torchvision

from patriot.assets import aircraft_classes
from patriot.data.crops import box_to_centre_size, crop_affine, image_to_tensor_layout, warp_crop
from patriot.devices import pick_device
from patriot.errors import PatriotError
from patriot.models.checkpoint import Checkpoint, load_checkpoint, load_model
from patriot.models.detector import DetectorConfig, detect
from patriot.pipelines.ground_assets import ground_detections
from patriot.pipelines.ground_tiles import TileLayout, concatenate, detect_in_tiles
from patriot.pipelines.people_stage import PEOPLE_RUNTIME, PeopleStage, load_people_stage, replace_people
from patriot.pipelines.weights import weights_dir
from patriot.records import Detections
from patriot.runtime import Runtime

TRAIN_COMMANDS = {
    "detector": "patriot train detector --data DIR --out runs/detector.pt --export src/patriot/weights/detector.pt",
    "hrnet": "patriot train hrnet --data DIR --out runs/hrnet.pt --export src/patriot/weights/hrnet.pt",
    "encdec": "patriot train encdec --data DIR --out runs/encdec.pt --export src/patriot/weights/encdec.pt",
}


def weights_path(model_name: str, given: str | Path | None = None) -> Path:
    """``given`` if set, else ``<model_name>.pt`` in :func:`weights_dir` (the shipped weights unless
    ``$PATRIOT_WEIGHTS`` names another directory); a missing file is a one-line error that names the
    command which makes it."""
    path = Path(given) if given is not None else weights_dir() / f"{model_name}.pt"
    if not path.is_file():
        raise PatriotError(
            f"no {model_name} weights at {path}; make them with `{TRAIN_COMMANDS[model_name]}`"
        )
    return path


def load_network(
    model_name: str, given: str | Path | None, device: torch.device, runtime: Runtime = "torch"
) -> tuple[torch.nn.Module, Checkpoint]:
    """The network of ``model_name``'s checkpoint (``given`` or the shipped one) and the checkpoint.
    On the ``onnx`` runtime the network is an :class:`~patriot.runtime.networks.OnnxNetwork` (the
    detector an :class:`~patriot.runtime.networks.OnnxDetector`) called like the torch module."""
    path = weights_path(model_name, given)
    if runtime == "torch":
        return load_model(path, model_name, device)
    from patriot.runtime.networks import OnnxDetector, OnnxNetwork

    saved = load_checkpoint(path, model_name)
    if model_name == "detector":
        return OnnxDetector(path, saved), saved  # type: ignore[return-value]
    config = saved.model_config()
    size = config.input_size
    size = (size, size) if isinstance(size, int) else tuple(size)
    return OnnxNetwork(model_name, path, saved, size), saved  # type: ignore[return-value]


# Detections of identical images by identical detector settings, shared by the top-down pipelines
# of one process (`patriot demo` and `patriot eval` run hrnet and encdec on the same frames):
# key → (aircraft detections, people and vehicle detections, the seconds they took when computed).
_SHARED: dict[tuple, tuple[dict[str, Detections], dict[str, Detections], float]] = {}
_SHARED_LIMIT = 4096


def _images_digest(images: dict[str, np.ndarray]) -> bytes:
    digest = hashlib.blake2b(digest_size=16)
    for name in sorted(images):
        digest.update(name.encode())
        digest.update(str(images[name].shape).encode())
        digest.update(np.ascontiguousarray(images[name]).data)
    return digest.digest()


@dataclass
class DetectorStage:
    """Faster R-CNN over a time step's images: aircraft (and, when asked, other classes) above
    ``score_threshold``, at most ``max_detections`` per camera. ``batch_cameras`` runs all cameras
    in one forward pass (False: one pass per camera, for the timing comparison). ``share`` reuses
    the detections of identical images from another pipeline with the same detector file and
    settings (``last_seconds`` then reports the time they took when computed, so that stage
    timings stay honest); ``weights`` names the detector file for that. ``runtime``: where
    ``model`` runs (torch, or an ONNX Runtime stand-in, :func:`load_network`). The same pass's
    people and vehicles (:func:`patriot.pipelines.ground_assets.ground_detections`, at most
    ``max_ground_detections`` a camera, above ``ground_score_threshold``, by default the
    aircraft's) are left in ``last_ground`` for the ground-asset stage. ``ground_tiles``: also look
    for them in overlapping tiles of each image, each at the detector's input size, merged with the
    full frame's (:mod:`patriot.pipelines.ground_tiles`; None: the full-frame pass only).
    ``people``: the people detector (:mod:`patriot.pipelines.people_stage`), whose boxes of its
    classes (person, and the vehicle classes where its checkpoint has them) replace this
    detector's in ``last_ground`` (its time is counted in ``last_seconds``); None: this
    detector's own person and vehicle boxes."""

    model: torch.nn.Module
    config: DetectorConfig
    device: torch.device
    score_threshold: float = 0.3
    max_detections: int = 10
    batch_cameras: bool = True
    share: bool = True
    weights: str = ""
    runtime: Runtime = "torch"
    last_seconds: float = 0.0
    max_ground_detections: int = 50
    ground_score_threshold: float | None = None  # None: ``score_threshold``
    last_ground: dict[str, Detections] = field(default_factory=dict)
    ground_tiles: TileLayout | None = None
    people: PeopleStage | None = None

    @classmethod
    def load(
        cls,
        checkpoint: str | Path | None,
        device: torch.device,
        runtime: Runtime = "torch",
        *,
        people_detector: bool = True,
        people_checkpoint: str | Path | None = None,
        people_score_threshold: float | None = None,
        **options,
    ) -> DetectorStage:
        """The detector from ``checkpoint`` (or the shipped one) and, with ``people_detector``, the
        people detector from ``people_checkpoint`` or the shipped ``people.pt`` when present."""
        people = None
        if people_detector:
            people_device = (
                device if PEOPLE_RUNTIME == "torch" and runtime == "torch" else torch.device("cpu")
            )
            people = load_people_stage(
                people_checkpoint, people_device, people_score_threshold, PEOPLE_RUNTIME
            )
        path = weights_path("detector", checkpoint)
        model, saved = load_network("detector", path, device, runtime)
        config = saved.model_config()
        return cls(
            model, config, device, weights=str(path.resolve()), runtime=runtime, people=people, **options
        )

    def __call__(self, images: dict[str, np.ndarray]) -> dict[str, Detections]:
        """Each camera's aircraft detections, best first; sets ``last_seconds``."""
        start = time.perf_counter()
        key = None
        if self.share and self.weights:
            settings = (
                self.weights,
                self.runtime,
                str(self.device),
                self.score_threshold,
                self.max_detections,
                self.ground_score_threshold,
                self.ground_tiles,
                None if self.people is None else (self.people.weights, self.people.thresholds()),
            )
            key = (*settings, self.batch_cameras, _images_digest(images))
            if key in _SHARED:
                found, ground, self.last_seconds = _SHARED[key]
                self.last_ground = dict(ground)
                return dict(found)
        out = self._detect(images)
        self.last_seconds = time.perf_counter() - start
        if key is not None:
            if len(_SHARED) >= _SHARED_LIMIT:
                _SHARED.pop(next(iter(_SHARED)))
            _SHARED[key] = (dict(out), dict(self.last_ground), self.last_seconds)
        return out

    def _detect_images(self, images: dict[str, np.ndarray], threshold: float) -> dict[str, Detections]:
        """Every class's detections above ``threshold`` in each image (one batch, or one image a
        pass without ``batch_cameras``), in that image's pixels."""
        if self.batch_cameras:
            return detect(self.model, self.config, images, self.device, threshold)
        found = {}
        for name, image in images.items():
            found.update(detect(self.model, self.config, {name: image}, self.device, threshold))
        return found

    def _detect(self, images: dict[str, np.ndarray]) -> dict[str, Detections]:
        ground_threshold = (
            self.score_threshold if self.ground_score_threshold is None else self.ground_score_threshold
        )
        threshold = min(self.score_threshold, ground_threshold)
        found = self._detect_images(images, threshold)
        ground = dict(found)
        if self.ground_tiles is not None:
            tiled = detect_in_tiles(
                images, self.ground_tiles, lambda tiles: self._detect_images(tiles, ground_threshold)
            )
            ground = {name: concatenate(d, tiled[name]) for name, d in found.items()}
        ground = {name: d[d.confidence >= ground_threshold] for name, d in ground.items()}
        if self.people is not None:
            people = self.people(images)
            classes = self.people.classes
            ground = {name: replace_people(d, people[name], classes) for name, d in ground.items()}
        self.last_ground = {
            name: ground_detections(d, self.max_ground_detections) for name, d in ground.items()
        }
        return {
            name: aircraft_detections(d[d.confidence >= self.score_threshold], self.max_detections)
            for name, d in found.items()
        }


def aircraft_detections(detections: Detections, max_detections: int, nms_iou: float = 0.5) -> Detections:
    """The aircraft among one camera's detections, best first, at most ``max_detections``, with
    non-maximum suppression across the aircraft classes at ``nms_iou`` (torchvision's
    ``ops.nms``). Faster R-CNN suppresses overlapping boxes within a class only (at the same 0.5
    by default), so one aircraft could come back as an F/A-18 box and an E-2 box; each then became
    a pose, the wrong-class one metres off (seen on the built-in scenario)."""
    aircraft = set(aircraft_classes())
    kept = detections[np.array([c in aircraft for c in detections.class_names], dtype=bool)]
    if len(kept) > 1:
        survivors = torchvision.ops.nms(
            torch.from_numpy(kept.boxes).float(), torch.from_numpy(kept.confidence).float(), nms_iou
        ).numpy()
        kept = kept[np.sort(survivors)]
    order = np.argsort(-kept.confidence, kind="stable")[:max_detections]
    return kept[order]


@dataclass
class Crop:
    """One detected aircraft's crop: ``affine`` (2, 3) maps image pixels to crop pixels."""

    camera: str
    index: int
    class_name: str
    score: float
    box: np.ndarray
    affine: np.ndarray
    pixels: np.ndarray  # (H, W, 3) BGR uint8


def crop_detections(
    images: dict[str, np.ndarray],
    detections: dict[str, Detections],
    output_size: tuple[int, int],
    padding: float,
) -> list[Crop]:
    """The crop of every detection, the box grown to the output's aspect × ``padding`` (as in training)."""
    boxes = {
        (camera, index): found.boxes[index]
        for camera, found in detections.items()
        for index in range(len(found))
    }
    return crop_boxes(images, boxes, detections, output_size, padding)


def crop_boxes(
    images: dict[str, np.ndarray],
    boxes: dict[tuple[str, int], np.ndarray],
    detections: dict[str, Detections],
    output_size: tuple[int, int],
    padding: float,
) -> list[Crop]:
    """Crops of new boxes [x0, y0, x1, y1] for existing detections, keyed (camera, detection index):
    each crop keeps its detection's class, score and index, with the new box."""
    crops = []
    aspect = output_size[0] / output_size[1]
    for (camera, index), box in boxes.items():
        centre, size = box_to_centre_size(box, aspect, padding)
        affine = crop_affine(centre, size, output_size)
        found = detections[camera]
        pixels = warp_crop(images[camera], affine, output_size)
        crops.append(
            Crop(camera, index, found.class_names[index], float(found.confidence[index]), box, affine, pixels)
        )
    return crops


def crops_tensor(crops: list[Crop], device: torch.device) -> torch.Tensor:
    """(n, 3, H, W) RGB float in [0, 1] of the crops."""
    return torch.from_numpy(np.stack([image_to_tensor_layout(c.pixels) for c in crops])).to(device)


def resolve_device(name: str) -> torch.device:
    return pick_device(name)


def load_top_down(
    model_name: str,
    checkpoint: str | Path | None,
    detector_checkpoint: str | Path | None,
    device: str,
    runtime: Runtime = "torch",
    **detector_options: object,
) -> tuple[DetectorStage, torch.nn.Module, object, list[str]]:
    """The detector stage and the second-stage network of a top-down pipeline, on one device and
    runtime: (detector, network, the network's model config, its keypoint names). Missing files
    are one-line errors. On ``onnx`` the torch device only carries the tensors (the CPU)."""
    torch_device = resolve_device(device) if runtime == "torch" else torch.device("cpu")
    detector = DetectorStage.load(detector_checkpoint, torch_device, runtime, **detector_options)
    model, saved = load_network(model_name, checkpoint, torch_device, runtime)
    return detector, model, saved.model_config(), list(saved.keypoints)
