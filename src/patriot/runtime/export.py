"""Export a checkpoint's network to ONNX (``torch.onnx``, the TorchScript exporter), with its
:class:`~patriot.runtime.metadata.OnnxMetadata` inside, checked against the torch network on the
given images before anything is written.

What each graph takes and gives (all images: :data:`~patriot.runtime.metadata.NORMALISATION`):

- ``detector``: ``images`` (batch, 3, H, W), the batch fixed at export (torchvision's Faster R-CNN
  handles each image of a batch in its own unrolled branch), H and W free → ``boxes`` (m, 4)
  [x0, y0, x1, y1] in input pixels, ``scores`` (m,), ``labels`` (m,) int64 (class ``i + 1`` is
  ``classes[i]``), ``image_index`` (m,) int64: all images' detections in one list;
- ``hrnet``: ``images`` (n, 3, h, w) crops → ``heatmaps`` (n, k, h/stride, w/stride);
- ``encdec``, ``higherhrnet``, ``pifpaf``: ``images`` (n, 3, h, w) → the torch network's dict
  outputs, one graph output per key (sorted);
- ``people``: ``images`` (n, 3, H, W) whole frames, H and W free (multiples of 32: the network is
  fully convolutional) → ``box`` (n, 4, H/4, W/4) and ``heatmap`` (n, C, H/4, W/4) for its C classes.

The check (:func:`check_outputs`): each detection with a score ≥ ``score_floor`` must have one of the
same image and class on the other side within :data:`BOX_TOLERANCE_PX`; each heatmap's decoded keypoint
(DARK sub-pixel peak) within :data:`KEYPOINT_TOLERANCE_PX`; every other output within
:data:`RELATIVE_TOLERANCE` of its largest value. A failed check is a one-line error and no file.
"""

from __future__ import annotations

import io
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from patriot.errors import PatriotError
from patriot.io import atomic_open
from patriot.models.checkpoint import Checkpoint, load_model
from patriot.runtime.metadata import OnnxMetadata, file_sha256

OPSET = 17  # ≥ 11 for torchvision's detection ops; 17 has every op these graphs use
# fp32 ONNX Runtime against fp32 torch differ in summation order only: ~1e-5 px on a keypoint,
# ~1e-4 px on a box (measured on the shipped networks). The limits sit far below what moves a pose:
# the keypoint solver's inputs are good to ~0.5 px, so 0.05 px is a tenth of that.
KEYPOINT_TOLERANCE_PX = 0.05
BOX_TOLERANCE_PX = 0.5
RELATIVE_TOLERANCE = 1e-3
HEATMAP_OUTPUTS = ("heatmaps", "heatmaps_high", "heatmaps_low")
# Graphs that take any image size besides the detector's: the people detector sees whole frames of
# whatever size and aspect each camera has.
FREE_SIZE_MODELS = ("people",)
MIN_KEYPOINT_CONFIDENCE = 0.2  # the pipelines drop weaker keypoints; their position is not checked


class _TupleOutputs(nn.Module):
    """A network with dict outputs as one returning them as a tuple, keys sorted."""

    def __init__(self, model: nn.Module, keys: list[str]):
        super().__init__()
        self.model, self.keys = model, keys

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, ...]:
        outputs = self.model(images)
        return tuple(outputs[key] for key in self.keys)


class _FlatDetections(nn.Module):
    """Faster R-CNN on a (batch, 3, H, W) tensor → all images' detections in one list."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, images: torch.Tensor) -> tuple[torch.Tensor, ...]:
        outputs = self.model(list(images.unbind(0)))
        index = [torch.full_like(out["labels"], i) for i, out in enumerate(outputs)]
        return (
            torch.cat([out["boxes"] for out in outputs]),
            torch.cat([out["scores"] for out in outputs]),
            torch.cat([out["labels"] for out in outputs]),
            torch.cat(index),
        )


DETECTOR_OUTPUTS = ("boxes", "scores", "labels", "image_index")


@dataclass
class ExportResult:
    """What :func:`export_network` wrote and how close the export came to torch (the worst case
    over the check images; nan where an output kind was absent)."""

    path: Path
    metadata: OnnxMetadata
    box_error_px: float
    keypoint_error_px: float
    relative_error: float


def export_network(
    model_name: str,
    checkpoint: str | Path,
    out: str | Path,
    images: np.ndarray,
    *,
    score_floor: float = 0.3,
    box_scale: float = 1.0,
) -> ExportResult:
    """Export ``checkpoint`` (a ``model_name`` checkpoint) to ``out``, checked on ``images``
    ((n, 3, H, W) float32 RGB in [0, 1]: resized frames for the detector, whose batch becomes n;
    crops for the top-down networks; resized frames for the bottom-up ones). ``box_scale``:
    original-image pixels per input pixel, so that the box tolerance is in image pixels."""
    checkpoint = Path(checkpoint)
    model, saved = load_model(checkpoint, model_name, "cpu")
    model = model.float().to(memory_format=torch.contiguous_format).eval()
    images = np.ascontiguousarray(images, dtype=np.float32)
    if images.ndim != 4 or images.shape[1] != 3 or len(images) == 0:
        raise PatriotError(f"export check images must be (n, 3, H, W) with n ≥ 1, got {images.shape}")
    sample = torch.from_numpy(images)
    with torch.no_grad():
        if model_name == "detector":
            wrapper: nn.Module = _FlatDetections(model)
            output_names, output_dict = list(DETECTOR_OUTPUTS), False
            dynamic = {"images": {2: "height", 3: "width"}}
        else:
            reference = model(sample)
            output_dict = isinstance(reference, dict)
            output_names = sorted(reference) if output_dict else ["heatmaps"]
            wrapper = _TupleOutputs(model, output_names) if output_dict else model
            free = model_name in FREE_SIZE_MODELS
            image_axes = {0: "batch", 2: "height", 3: "width"} if free else {0: "batch"}
            output_axes = {0: "batch", 2: "out_height", 3: "out_width"} if free else {0: "batch"}
            dynamic = {"images": image_axes, **{name: output_axes for name in output_names}}
        expected = [t.numpy() for t in _as_tuple(wrapper(sample))]
        buffer = io.BytesIO()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the TorchScript exporter's tracer warnings on torchvision
            torch.onnx.export(
                wrapper,
                (sample,),
                buffer,
                dynamo=False,
                opset_version=OPSET,
                input_names=["images"],
                output_names=output_names,
                dynamic_axes=dynamic,
                do_constant_folding=True,
            )
    config = saved.model_config()
    metadata = OnnxMetadata(
        model_name=model_name,
        checkpoint_sha256=file_sha256(checkpoint),
        classes=network_classes(saved),
        keypoints=tuple(saved.keypoints),
        input_size=(int(images.shape[3]), int(images.shape[2])),
        batch=len(images) if model_name == "detector" else 0,
        outputs=tuple(output_names),
        output_dict=output_dict,
    )
    data = _with_metadata(buffer.getvalue(), metadata)
    got = _run_bytes(data, images)
    errors = check_outputs(
        dict(zip(output_names, expected, strict=True)),
        dict(zip(output_names, got, strict=True)),
        model_name,
        score_floor=score_floor,
        box_scale=box_scale,
        input_size=metadata.input_size,
        sigma=float(getattr(config, "sigma", 2.0)),
        where=str(checkpoint),
    )
    out = Path(out)
    with atomic_open(out, "wb") as handle:
        handle.write(data)
    return ExportResult(out, metadata, *errors)


def network_classes(saved: Checkpoint) -> tuple[str, ...]:
    """The classes a checkpoint's network tells apart: the detector's labels (``class i + 1``),
    else the classes the checkpoint records (its config's when it records none)."""
    config = saved.model_config()
    if saved.model_name == "detector":
        return tuple(config.class_names)
    return tuple(saved.classes or getattr(config, "classes", ()))


def _as_tuple(value: object) -> tuple[torch.Tensor, ...]:
    return value if isinstance(value, tuple) else (value,)  # type: ignore[return-value]


def _with_metadata(data: bytes, metadata: OnnxMetadata) -> bytes:
    import onnx

    proto = onnx.load_from_string(data)
    del proto.metadata_props[:]
    for key, value in metadata.to_props().items():
        entry = proto.metadata_props.add()
        entry.key, entry.value = key, value
    proto.producer_name = "patriot"
    return proto.SerializeToString()


def _run_bytes(data: bytes, images: np.ndarray) -> list[np.ndarray]:
    import onnxruntime

    from patriot.runtime.session import session_options

    session = onnxruntime.InferenceSession(data, session_options(), providers=["CPUExecutionProvider"])
    return session.run(None, {"images": images})


def check_outputs(
    expected: dict[str, np.ndarray],
    got: dict[str, np.ndarray],
    model_name: str,
    *,
    score_floor: float,
    box_scale: float,
    input_size: tuple[int, int],
    where: str,
    sigma: float = 2.0,
) -> tuple[float, float, float]:
    """Compare ONNX Runtime's outputs with torch's (see the module's docstring) → the worst box
    error (image px), keypoint error (input px) and relative error; a failure is a
    :class:`PatriotError` saying which limit was passed and by how much."""
    box_error = keypoint_error = relative_error = float("nan")
    if model_name == "detector":
        box_error = _box_error(expected, got, score_floor) * box_scale
        if box_error > BOX_TOLERANCE_PX:
            raise PatriotError(
                f"{where}: the ONNX detector's boxes are {box_error:.3g} px from torch's "
                f"(limit {BOX_TOLERANCE_PX} px); no file written"
            )
        return box_error, keypoint_error, relative_error
    relative_error = 0.0
    for name, want in expected.items():
        scale = max(1.0, float(np.abs(want).max(initial=0.0)))
        relative_error = max(relative_error, float(np.abs(got[name] - want).max(initial=0.0)) / scale)
    if relative_error > RELATIVE_TOLERANCE:
        raise PatriotError(
            f"{where}: the ONNX {model_name} outputs differ from torch's by {relative_error:.3g} of "
            f"their range (limit {RELATIVE_TOLERANCE}); no file written"
        )
    for name in HEATMAP_OUTPUTS:
        if name in expected:
            error = _keypoint_error(expected[name], got[name], input_size, sigma)
            keypoint_error = error if np.isnan(keypoint_error) else max(keypoint_error, error)
    if keypoint_error > KEYPOINT_TOLERANCE_PX:
        raise PatriotError(
            f"{where}: the ONNX {model_name} keypoints are {keypoint_error:.3g} px from torch's "
            f"(limit {KEYPOINT_TOLERANCE_PX} px); no file written"
        )
    return box_error, keypoint_error, relative_error


def _box_error(expected: dict[str, np.ndarray], got: dict[str, np.ndarray], score_floor: float) -> float:
    """The largest corner distance (input px) from a detection of score ≥ ``score_floor`` on one
    side to the nearest of the same image and class on the other, both ways; inf when one has no
    counterpart. Scores within :data:`SCORE_MARGIN` of the floor may fall either side of it, so a
    detection needs a counterpart only above floor + margin and finds one above floor − margin."""
    return max(_one_way_error(expected, got, score_floor), _one_way_error(got, expected, score_floor))


SCORE_MARGIN = 0.01


def _one_way_error(ours: dict[str, np.ndarray], theirs: dict[str, np.ndarray], score_floor: float) -> float:
    worst = 0.0
    for box, image, label, score in zip(
        ours["boxes"], ours["image_index"], ours["labels"], ours["scores"], strict=True
    ):
        if score < score_floor + SCORE_MARGIN:
            continue
        keep = (
            (theirs["image_index"] == image)
            & (theirs["labels"] == label)
            & (theirs["scores"] >= score_floor - SCORE_MARGIN)
        )
        if not keep.any():
            return float("inf")
        distance = np.abs(theirs["boxes"][keep].astype(float) - box.astype(float)).max(axis=1)
        worst = max(worst, float(distance.min()))
    return worst


def _keypoint_error(
    expected: np.ndarray, got: np.ndarray, input_size: tuple[int, int], sigma: float
) -> float:
    """The largest distance (input px) between the DARK-refined peaks of torch's and ONNX
    Runtime's heatmaps (n, k, h, w), over the channels whose torch peak is ≥
    :data:`MIN_KEYPOINT_CONFIDENCE` and unique (a channel with two maxima equal to within
    :data:`RELATIVE_TOLERANCE` has no one keypoint to compare; the raw check bounds it)."""
    from patriot.data.codecs import HeatmapCodec

    n, k, _, w = expected.shape
    stride = max(1, round(input_size[0] / w))
    codec = HeatmapCodec(input_size, stride, sigma)
    want_xy, want_conf = codec.decode(expected.astype(np.float32), "dark")
    got_xy, _ = codec.decode(got.astype(np.float32), "dark")
    flat_want, flat_got = expected.reshape(n, k, -1), got.reshape(n, k, -1)
    cell_want, cell_got = flat_want.argmax(axis=2), flat_got.argmax(axis=2)
    at_got = np.take_along_axis(flat_want, cell_got[..., None], axis=2)[..., 0]
    tie = (cell_want != cell_got) & (flat_want.max(axis=2) - at_got <= RELATIVE_TOLERANCE)
    compared = (want_conf >= MIN_KEYPOINT_CONFIDENCE) & ~tie
    if not compared.any():
        return 0.0
    return float(np.linalg.norm(want_xy - got_xy, axis=-1)[compared].max())


def check_inputs(
    model_name: str,
    config: object,
    images: dict[str, np.ndarray],
    boxes: list[tuple[str, np.ndarray]],
    *,
    padding: float = 1.25,
) -> tuple[np.ndarray, float]:
    """The images a ``model_name`` network is checked on, made as its pipeline makes them, from
    one time step's camera images (BGR uint8 (H, W, 3), by name) and aircraft boxes ((camera,
    [x0, y0, x1, y1] px), for the crops of the top-down networks) → ((n, 3, H, W) float32, the
    original-image pixels per input pixel). The detector gets every camera's resized frame (n is
    its batch), the bottom-up networks and the people detector the first camera's."""
    from patriot.data.crops import (
        box_to_centre_size,
        crop_affine,
        fit_size,
        image_to_tensor_layout,
        resize_image,
        warp_crop,
    )

    names = sorted(images)
    if not names:
        raise PatriotError("no images to check the export on")
    if model_name == "detector":
        resized = []
        for name in names:
            image = images[name]
            size = fit_size(image.shape[1], image.shape[0], config.min_size, config.max_size)  # type: ignore[attr-defined]
            resized.append(resize_image(image, size)[0])
        scale = images[names[0]].shape[1] / resized[0].shape[1]
        return np.stack([image_to_tensor_layout(image) for image in resized]), scale
    if model_name == "people":
        from patriot.models.people import frame_tensor

        image = images[names[0]]
        tensor, affine = frame_tensor(image, config.input_width)  # type: ignore[attr-defined]
        return tensor[None], 1.0 / float(affine[0, 0])
    size = config.input_size  # type: ignore[attr-defined]
    size = (size, size) if isinstance(size, int) else tuple(size)
    if model_name in ("higherhrnet", "pifpaf"):
        image = images[names[0]]
        return image_to_tensor_layout(resize_image(image, size)[0])[None], image.shape[1] / size[0]
    if not boxes:
        raise PatriotError("no aircraft in the check frames to crop for the export check")
    crops = []
    for camera, box in boxes:
        centre, extent = box_to_centre_size(np.asarray(box, dtype=float), size[0] / size[1], padding)
        crops.append(
            image_to_tensor_layout(warp_crop(images[camera], crop_affine(centre, extent, size), size))
        )
    return np.stack(crops), 1.0
