"""Checkpoints: a network's weights with what made them (the torchvision ``Weights`` record idea).

A checkpoint file is ``torch.save`` of a plain dict (tensors, str, numbers, lists, dicts only), so it
loads with ``torch.load(weights_only=True)``: no code runs when a file is opened. It records the
model name and config (enough to rebuild the network), the keypoint set, the classes, the data it
was trained on, the command line, the metrics and the per-epoch history; a training checkpoint also
carries the optimizer, scheduler, RNG and progress for an exact ``--resume``.

Errors are one line naming the file: a truncated or corrupt file, a file that is no checkpoint,
a checkpoint of another model (``detector`` loaded as ``hrnet``), weights that do not fit.
"""

from __future__ import annotations

import datetime
import json
import pickle
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from patriot import __version__
from patriot.errors import PatriotError
from patriot.io import atomic_open
from patriot.models import MODEL_NAMES, build_model, config_from_json
from patriot.weights.records import check_shipped_weights

FORMAT = "patriot-checkpoint/1"


def plain(value: Any) -> Any:
    """``value`` as plain JSON data (NumPy scalars and arrays become numbers and lists)."""

    def convert(obj: Any) -> Any:
        if isinstance(obj, np.ndarray):
            return obj.tolist()
        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, Path):
            return str(obj)
        raise TypeError(f"not plain data: {type(obj).__name__}")

    return json.loads(json.dumps(value, default=convert))


@dataclass
class Checkpoint:
    """A network's weights and provenance. ``config`` is the model config's JSON form;
    ``training`` (None in a shipped checkpoint) holds optimizer/scheduler/RNG state and progress."""

    model_name: str
    config: dict[str, Any]
    state_dict: dict[str, torch.Tensor]
    keypoints: list[str] = field(default_factory=list)
    classes: list[str] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)
    command: str = ""
    metrics: dict[str, Any] = field(default_factory=dict)
    history: list[dict[str, Any]] = field(default_factory=list)
    training: dict[str, Any] | None = None
    created: str = ""
    patriot_version: str = __version__

    def model_config(self) -> Any:
        """The config dataclass (e.g. :class:`~patriot.models.hrnet.HRNetConfig`)."""
        return config_from_json(self.model_name, self.config)


def fast_layout(model: nn.Module) -> nn.Module:
    """``model`` with its 4-D weights in channels-last (NHWC) memory order, in place.

    Every network here is convolutional; oneDNN's convolutions run NHWC much faster on this CPU
    (measured: an HRNet training step on 8 crops of 192 px 2.3 s → 1.1 s, inference 1.2×, the
    detector's step ≈ 1.2×; one thread) and so do cuDNN's under mixed precision. Inputs need no
    conversion: a convolution with NHWC weights returns NHWC. The values are the same; only the
    floating-point summation order, hence the last bits, differ."""
    return model.to(memory_format=torch.channels_last)


def load_weights(model: nn.Module, state_dict: dict[str, torch.Tensor], where: str) -> None:
    """``model.load_state_dict`` with a one-line error when the weights do not fit the network."""
    try:
        model.load_state_dict(state_dict)
    except RuntimeError as exc:
        detail = " ".join(str(exc).split())[:200]
        raise PatriotError(f"{where}: weights do not fit the network ({detail})") from None


def save_checkpoint(path: str | Path, checkpoint: Checkpoint, *, half: bool = False) -> None:
    """Write atomically. ``half`` stores floating-point weights as float16 (shipping size); they
    load back into float32 networks."""
    state = {
        k: (v.detach().cpu().half() if half and v.is_floating_point() else v.detach().cpu())
        for k, v in checkpoint.state_dict.items()
    }
    payload = {
        "format": FORMAT,
        "model_name": checkpoint.model_name,
        "config": plain(checkpoint.config),
        "state_dict": state,
        "keypoints": list(checkpoint.keypoints),
        "classes": list(checkpoint.classes),
        "data": plain(checkpoint.data),
        "command": checkpoint.command,
        "metrics": plain(checkpoint.metrics),
        "history": plain(checkpoint.history),
        "training": checkpoint.training,
        "created": checkpoint.created or datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "patriot_version": checkpoint.patriot_version,
    }
    with atomic_open(path, "wb") as handle:
        torch.save(payload, handle)


def load_checkpoint(
    path: str | Path, expected: str | None = None, map_location: torch.device | str = "cpu"
) -> Checkpoint:
    """Read a checkpoint; ``expected`` is the model name the caller needs (else any of
    :data:`patriot.models.MODEL_NAMES`). A shipped file must match its record
    (:func:`patriot.weights.records.check_shipped_weights`). Every failure is a one-line
    :class:`PatriotError`."""
    path = Path(path)
    if not path.is_file():
        raise PatriotError(f"{path}: no such checkpoint file")
    check_shipped_weights(path)
    try:
        payload = torch.load(path, map_location=map_location, weights_only=True)
    except (RuntimeError, EOFError, pickle.UnpicklingError, zipfile.BadZipFile, ValueError, OSError) as exc:
        reason = " ".join(str(exc).split())[:120]
        raise PatriotError(f"{path}: not a readable checkpoint (truncated or corrupt: {reason})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise PatriotError(f"{path}: not a patriot checkpoint (no {FORMAT!r} format tag)")
    name = payload.get("model_name")
    if name not in MODEL_NAMES:
        raise PatriotError(f"{path}: checkpoint of unknown model {name!r}")
    if expected is not None and name != expected:
        raise PatriotError(
            f"{path}: this is a {name!r} checkpoint, not {expected!r} "
            f"(make one with `patriot train {expected} --data DIR --out CKPT`)"
        )
    try:
        return Checkpoint(
            model_name=name,
            config=payload["config"],
            state_dict=payload["state_dict"],
            keypoints=list(payload.get("keypoints") or []),
            classes=list(payload.get("classes") or []),
            data=payload.get("data") or {},
            command=payload.get("command") or "",
            metrics=payload.get("metrics") or {},
            history=list(payload.get("history") or []),
            training=payload.get("training"),
            created=payload.get("created") or "",
            patriot_version=payload.get("patriot_version") or "",
        )
    except KeyError as exc:
        raise PatriotError(f"{path}: checkpoint lacks {exc.args[0]!r}") from None


def training_log_path(checkpoint: str | Path) -> Path:
    """Where the training run that writes ``checkpoint`` keeps its log: ``CKPT.log.jsonl`` beside it."""
    checkpoint = Path(checkpoint)
    return checkpoint.with_name(checkpoint.name + ".log.jsonl")


def load_model(
    path: str | Path, expected: str, device: torch.device | str = "cpu"
) -> tuple[nn.Module, Checkpoint]:
    """Load the checkpoint at ``path`` as model ``expected`` → (network in eval mode, checkpoint)."""
    checkpoint = load_checkpoint(path, expected)
    try:
        config = checkpoint.model_config()
    except (TypeError, KeyError) as exc:
        raise PatriotError(f"{path}: bad {expected} config in checkpoint ({exc})") from None
    model = build_model(expected, config)
    load_weights(model, checkpoint.state_dict, str(path))
    return fast_layout(model.to(device)).eval(), checkpoint


def export_checkpoint(source: str | Path, destination: str | Path) -> Checkpoint:
    """Write a shipping copy of a training checkpoint: weights in float16, no training state."""
    checkpoint = load_checkpoint(source)
    checkpoint.training = None
    save_checkpoint(destination, checkpoint, half=True)
    return checkpoint
