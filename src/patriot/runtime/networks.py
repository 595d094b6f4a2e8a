"""ONNX models standing in for the torch networks inside the pipelines: called like the torch
module (torch tensors in, torch tensors out), run by ONNX Runtime. On first use each one loads its
export from :func:`cache_dir` (``<model>-<checkpoint sha256>[-b<batch>].onnx``) or, when there is
none, exports the checkpoint there (:func:`patriot.runtime.export.export_network`), checked
against torch on the very inputs of that first call. A cached file whose metadata does not match
the checkpoint is refused (one-line error)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from patriot.models.checkpoint import Checkpoint
from patriot.runtime.export import network_classes
from patriot.runtime.metadata import file_sha256
from patriot.runtime.session import OnnxModel


def cache_dir() -> Path:
    """``$PATRIOT_ONNX_CACHE``, else ``onnx/`` in platformdirs' user cache directory for patriot."""
    given = os.environ.get("PATRIOT_ONNX_CACHE")
    if given:
        return Path(given)
    import platformdirs

    return Path(platformdirs.user_cache_dir("patriot")) / "onnx"


class _CachedExport:
    """The checkpoint, its sha256 and the metadata a pipeline needs of its export."""

    def __init__(self, model_name: str, path: str | Path, saved: Checkpoint, threads: int | None):
        self.model_name, self.checkpoint, self.threads = model_name, Path(path), threads
        self.sha256 = file_sha256(self.checkpoint)
        self.classes = network_classes(saved)
        self.keypoints = tuple(saved.keypoints)
        self.model: OnnxModel | None = None

    def load(self, images: np.ndarray, file_name: str, **expected: object) -> OnnxModel:
        """The export at ``cache_dir() / file_name``, made first (checked on ``images``) if absent."""
        from patriot.runtime.export import export_network

        path = cache_dir() / file_name
        if not path.is_file():
            export_network(self.model_name, self.checkpoint, path, images)
        return OnnxModel(
            path,
            self.threads,
            model_name=self.model_name,
            checkpoint_sha256=self.sha256,
            keypoints=self.keypoints,
            classes=self.classes,
            **expected,
        )

    def eval(self):
        return self


class OnnxNetwork(_CachedExport):
    """A keypoint / encoder-decoder / bottom-up network: ``(n, 3, H, W)`` tensor → its output
    tensor, or dict of tensors, as the torch module returns them (on the CPU). ``input_size``:
    the (width, height) its export must have been made for; None for a graph of free size (the
    people detector's whole frames)."""

    def __init__(
        self,
        model_name: str,
        path: str | Path,
        saved: Checkpoint,
        input_size: tuple[int, int] | None,
        threads: int | None = None,
    ):
        super().__init__(model_name, path, saved, threads)
        self.input_size = None if input_size is None else tuple(input_size)

    def __call__(self, images: torch.Tensor) -> torch.Tensor | dict[str, torch.Tensor]:
        array = images.detach().float().cpu().numpy()
        if self.model is None:
            sized = {} if self.input_size is None else {"input_size": self.input_size}
            self.model = self.load(array, f"{self.model_name}-{self.sha256}.onnx", batch=0, **sized)
        outputs = self.model.run(array)
        if not self.model.metadata.output_dict:
            return torch.from_numpy(next(iter(outputs.values())))
        return {name: torch.from_numpy(value) for name, value in outputs.items()}


class OnnxDetector(_CachedExport):
    """The Faster R-CNN detector: a list of (3, H, W) tensors of one size → per image a dict of
    ``boxes`` (d, 4), ``scores`` (d,), ``labels`` (d,) as torchvision's model returns them.

    The export takes one image (``-b1``) and a call runs its images one after another: on a CPU
    the exported graph is no faster per image in a batch (``benchmarks/topdown.py``: batching the 7
    cameras took 1.65× as long), and a fixed batch would make a call on fewer images (a time step
    whose detector looks at some cameras only) pay for blank ones."""

    def __init__(self, path: str | Path, saved: Checkpoint, threads: int | None = None):
        super().__init__("detector", path, saved, threads)

    def __call__(self, images: list[torch.Tensor]) -> list[dict[str, torch.Tensor]]:
        if not images:
            return []
        results: list[dict[str, torch.Tensor]] = []
        for image in images:
            array = image.detach().float().cpu().numpy()[None]
            if self.model is None:
                self.model = self.load(array, f"detector-{self.sha256}-b1.onnx", batch=1)
            try:
                out = self.model.run(array)
            except Exception as exc:  # onnxruntime's errors are untyped
                if EMPTY_BOX_HEAD not in str(exc):
                    raise
                results.append(_no_detections())
                continue
            results.append({name: torch.from_numpy(out[name]) for name in ("boxes", "scores", "labels")})
        return results


# The exported box head reshapes its (proposals, 4 · classes) regression to (proposals, −1), which
# ONNX Runtime refuses for zero proposals: an image where the RPN keeps no proposal at all (an
# empty stretch of sky or sea, such as a tile of one). torch's model returns no detections there.
EMPTY_BOX_HEAD = "requested shape:{0,-1}"


def _no_detections() -> dict[str, torch.Tensor]:
    """torchvision's output for an image with nothing found."""
    return {
        "boxes": torch.zeros((0, 4), dtype=torch.float32),
        "scores": torch.zeros(0, dtype=torch.float32),
        "labels": torch.zeros(0, dtype=torch.int64),
    }
