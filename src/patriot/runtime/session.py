"""An ONNX Runtime session over an exported patriot model: the providers this machine has, the
CPU settings that pay on a few cores, and the model's metadata checked at load."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from patriot.errors import PatriotError
from patriot.runtime.metadata import OnnxMetadata

# Fastest first; CPUExecutionProvider is always there.
PREFERRED_PROVIDERS = ("TensorrtExecutionProvider", "CUDAExecutionProvider", "CPUExecutionProvider")


def providers() -> list[str]:
    """The execution providers to use, fastest first, among ``onnxruntime.get_available_providers()``."""
    import onnxruntime

    available = set(onnxruntime.get_available_providers())
    return [name for name in PREFERRED_PROVIDERS if name in available] or ["CPUExecutionProvider"]


def default_threads() -> int:
    """Intra-op threads: torch's thread count (what ``--threads`` sets), else one per core."""
    try:
        import torch

        return max(1, torch.get_num_threads())
    except ImportError:  # pragma: no cover - torch is a dependency
        return max(1, os.cpu_count() or 1)


def session_options(threads: int | None = None):
    """All graph optimisations (constant folding, conv + batch-norm / activation fusion, layout
        transforms), ``threads`` intra-op threads (default :func:`default_threads`), one inter-op
        thread (the graphs are one chain of convolutions: a second pool only competes for the cores),
    and threads that sleep between runs rather than spin."""
    import onnxruntime

    options = onnxruntime.SessionOptions()
    options.graph_optimization_level = onnxruntime.GraphOptimizationLevel.ORT_ENABLE_ALL
    options.intra_op_num_threads = threads or default_threads()
    options.inter_op_num_threads = 1
    options.execution_mode = onnxruntime.ExecutionMode.ORT_SEQUENTIAL
    options.log_severity_level = 3  # errors only: the CPU provider's fallback notes are not news
    # no busy-waiting for the next run: ONNX Runtime's pool otherwise spins its threads after each
    # run and takes the cores from whatever comes next (torch, OpenCV, SciPy); on 2 cores a live
    # hrnet step took 4-5x as long with it (benchmarks/results/live.json shows the rate without)
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return options


class OnnxModel:
    """One exported model in an ONNX Runtime session. ``expected`` fields (see
    :meth:`OnnxMetadata.check`) must match the model's metadata, else a one-line error."""

    def __init__(self, path: str | Path, threads: int | None = None, **expected: object):
        import onnxruntime

        self.path = Path(path)
        if not self.path.is_file():
            raise PatriotError(f"{self.path}: no such ONNX model")
        try:
            self.session = onnxruntime.InferenceSession(
                str(self.path), session_options(threads), providers=providers()
            )
        except Exception as exc:  # onnxruntime raises its own untyped errors for bad files
            reason = " ".join(str(exc).split())[:160]
            raise PatriotError(f"{self.path}: not a loadable ONNX model ({reason})") from None
        props = self.session.get_modelmeta().custom_metadata_map
        self.metadata = OnnxMetadata.from_props(props, str(self.path))
        self.metadata.check(str(self.path), **expected)
        self.input_name = self.session.get_inputs()[0].name
        self.output_names = [output.name for output in self.session.get_outputs()]

    @property
    def providers(self) -> list[str]:
        return self.session.get_providers()

    def run(self, images: np.ndarray) -> dict[str, np.ndarray]:
        """(n, 3, H, W) float32 images (see :data:`~patriot.runtime.metadata.NORMALISATION`) →
        the outputs by name."""
        values = self.session.run(None, {self.input_name: np.ascontiguousarray(images, dtype=np.float32)})
        return dict(zip(self.output_names, values, strict=True))
