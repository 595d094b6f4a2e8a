"""What the training tests share: a short training config on the toy dataset and a weights
comparison."""

from __future__ import annotations

import torch

from patriot.training.engine import TrainConfig


def short_config(**changes) -> TrainConfig:
    """Two epochs of batch 2 at lr 1e-3, no validation, no progress bar, a log line every step."""
    values = dict(
        epochs=2, batch_size=2, lr=1e-3, warmup_steps=2, validate=False, progress=False, log_every=1
    )
    values.update(changes)
    return TrainConfig(**values)


def same_weights(a: dict, b: dict) -> bool:
    """Whether two state dicts hold the same tensors under the same names."""
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)
