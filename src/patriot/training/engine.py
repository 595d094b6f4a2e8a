"""The training loop shared by every model: progress bar with loss and ETA (tqdm), validation each
epoch, a checkpoint every N steps, every few minutes and at each epoch's end, and an exact
``--resume``.

Exactness: the data order of epoch e is ``default_rng([seed, e]).permutation(n)`` (with
``repeat_factor``, a permutation of the epoch's repeated samples, :mod:`patriot.training.repeat_factor`), each sample's
augmentation is seeded by (seed, epoch, index) (:mod:`patriot.data.augment`), the DataLoader has
its own generator (it draws nothing from torch's global RNG), and a checkpoint stores the weights,
optimizer, scheduler, torch RNG and (epoch, batch, step). So a run of N steps and a run of k steps +
resume + N − k steps end with identical weights (on one device and thread count).

SIGINT/SIGTERM ask the loop to stop after the current step; it then writes a checkpoint and
returns, so ``--resume`` continues exactly (that is how training survives being stopped).
"""

from __future__ import annotations

import json
import math
import os
import signal
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset
from tqdm import tqdm

from patriot.devices import pick_device
from patriot.errors import PatriotError
from patriot.models.checkpoint import (
    Checkpoint,
    fast_layout,
    load_checkpoint,
    load_weights,
    plain,
    save_checkpoint,
    training_log_path,
)
from patriot.training.repeat_factor import RepeatFactors, epoch_samples, repeat_factors


@dataclass(frozen=True)
class TrainConfig:
    """Options of one training run (stored in its checkpoint). ``lr`` is the peak learning rate of
    a linear warm-up then cosine decay to ``lr · final_lr_fraction``; ``max_steps`` stops early
    (smoke tests, timing); ``val_limit`` caps the validation items."""

    epochs: int = 10
    batch_size: int = 8
    lr: float = 1e-3
    weight_decay: float = 1e-4
    warmup_steps: int = 100
    final_lr_fraction: float = 0.02
    grad_clip: float = 10.0
    seed: int = 0
    device: str = "auto"
    workers: int = 0
    checkpoint_every: int = 200
    checkpoint_minutes: float = 5.0
    log_every: int = 10
    max_steps: int | None = None
    val_limit: int = 200
    validate: bool = True
    progress: bool = True
    init: str | None = None  # weights (a checkpoint of the same model and configuration) to start from
    # another model's checkpoint whose backbone starts this one (the task's start_from_backbone)
    init_backbone: str | None = None
    # repeat-factor sampling threshold t (a fraction of images; None: each image once an epoch)
    repeat_factor: float | None = None

    # options that must match for a resume to be exact
    RESUME_FIELDS = (
        "epochs",
        "batch_size",
        "lr",
        "weight_decay",
        "warmup_steps",
        "final_lr_fraction",
        "seed",
        "repeat_factor",
    )


class TrainingTask(Protocol):
    """One trainable model with its data (see :mod:`patriot.training.tasks`)."""

    name: str
    train_set: Dataset
    # configuration fields a run started with --init may set differently from its start weights:
    # calibrations set from validation at export, and sizes the weights do not depend on
    init_may_differ: tuple[str, ...]

    def model_config(self) -> Any: ...

    def build_model(self) -> nn.Module: ...

    def collate(self, samples: list[Any]) -> Any: ...

    def loss(
        self, model: nn.Module, batch: Any, device: torch.device
    ) -> tuple[torch.Tensor, dict[str, float]]: ...

    def validate(
        self, model: nn.Module, device: torch.device, limit: int, progress: bool
    ) -> dict[str, Any]: ...

    def metadata(self) -> dict[str, Any]: ...

    def final_config(self, model_config: Any, metrics: dict[str, Any]) -> Any: ...


class WarmupCosine:
    """LambdaLR factor: linear warm-up over ``warmup`` steps, then cosine decay to ``floor``.
    A callable object (not a lambda) so LambdaLR's state dict keeps it."""

    def __init__(self, total: int, warmup: int, floor: float):
        self.total, self.warmup, self.floor = int(total), int(warmup), float(floor)

    def __call__(self, step: int) -> float:
        if step < self.warmup:
            return (step + 1) / self.warmup
        progress = min(1.0, (step - self.warmup) / max(1, self.total - self.warmup))
        return self.floor + (1.0 - self.floor) * 0.5 * (1.0 + math.cos(math.pi * progress))


def epoch_batches(n: int, batch_size: int, seed: int, epoch: int) -> list[list[int]]:
    """The batches of sample indices of one epoch (the last partial batch dropped unless it is the only one)."""
    order = np.random.default_rng([int(seed), int(epoch)]).permutation(n)
    if n <= batch_size:
        return [order.tolist()]
    return [order[i : i + batch_size].tolist() for i in range(0, n - batch_size + 1, batch_size)]


def epoch_keys(
    n: int, batch_size: int, seed: int, epoch: int, factors: np.ndarray | None = None
) -> list[list[tuple[int, ...]]]:
    """The batches of dataset keys of one epoch: ``(epoch, index)`` in :func:`epoch_batches`'s
    order, or with repeat ``factors`` ((n,) float ≥ 1) ``(epoch, index, copy)`` for each repeated
    sample (:func:`patriot.training.repeat_factor.epoch_samples`), batched by the same rule."""
    if factors is None:
        return [[(epoch, i) for i in batch] for batch in epoch_batches(n, batch_size, seed, epoch)]
    samples = [(epoch, index, copy) for index, copy in epoch_samples(factors, seed, epoch)]
    if len(samples) <= batch_size:
        return [samples]
    return [samples[i : i + batch_size] for i in range(0, len(samples) - batch_size + 1, batch_size)]


def sampling_factors(task: TrainingTask, config: TrainConfig) -> RepeatFactors | None:
    """The task's repeat factors for ``config.repeat_factor`` (None when off); a one-line error for
    a task whose items have no categories to balance."""
    if config.repeat_factor is None:
        return None
    categories = getattr(task, "image_categories", None)
    if categories is None:
        raise PatriotError(f"--repeat-factor: {task.name} has no per-image categories to balance")
    return repeat_factors(categories(), config.repeat_factor)


@contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """An event set by SIGINT/SIGTERM while inside (main thread only; elsewhere never set)."""
    event = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield event
        return
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    for sig in previous:
        signal.signal(sig, lambda *_: event.set())
    try:
        yield event
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


class LogFile:
    """JSON-lines training log next to the checkpoint (``CKPT.log.jsonl``), one record per line."""

    def __init__(self, path: Path):
        self.path = path
        path.parent.mkdir(parents=True, exist_ok=True)

    def write(self, record: dict[str, Any]) -> None:
        with open(self.path, "a") as handle:
            handle.write(json.dumps(record, separators=(",", ":")) + "\n")


log_path = training_log_path  # where a run writing ``out`` logs (models.checkpoint)


def _start_from(model: nn.Module, model_config: Any, path: str, task: TrainingTask) -> None:
    """Load the weights of checkpoint ``path`` (shipped or training) into the fresh ``model``: the
    same model and configuration (but for the task's ``init_may_differ`` fields), else a one-line
    error. A task with its own ``start_from(model, model_config, path)`` (one that may start from
    weights of another shape, e.g. a detector given new classes) loads them itself. Optimizer and
    schedule start anew."""
    own = getattr(task, "start_from", None)
    if own is not None:
        own(model, model_config, path)
        return
    saved = load_checkpoint(path, task.name)

    def shape(config: dict) -> dict:
        return {k: v for k, v in plain(config).items() if k not in task.init_may_differ}

    # read through the config dataclass, so fields added since the start weights were saved take
    # their defaults (what loading those weights anywhere else gives them)
    if shape(saved.model_config().to_json()) != shape(model_config.to_json()):
        raise PatriotError(f"--init {path}: a {task.name} with another configuration than this run's")
    load_weights(model, saved.state_dict, path)


def train(
    task: TrainingTask, config: TrainConfig, out: str | Path, *, resume: bool = False, command: str = ""
) -> Checkpoint:
    """Train ``task`` by ``config`` into the checkpoint ``out``; returns the last checkpoint written.

    ``resume``: continue ``out`` exactly (a missing ``out`` starts afresh, so one command line
    can be rerun until done). Without ``resume`` an existing ``out`` is an error.
    """
    out = Path(out)
    if out.exists() and not resume:
        raise PatriotError(f"{out}: exists; pass --resume to continue it or remove it to start over")
    device = pick_device(config.device)
    torch.manual_seed(config.seed)
    model = fast_layout(task.build_model().to(device))
    model_config = task.model_config()
    if config.init is not None and config.init_backbone is not None:
        raise PatriotError("--init and --init-backbone: give one start, not both")
    fresh = not (resume and out.exists())  # a resumed run has its own weights
    if config.init is not None and fresh:
        _start_from(model, model_config, config.init, task)
    if config.init_backbone is not None and fresh:
        start_from_backbone = getattr(task, "start_from_backbone", None)
        if start_from_backbone is None:
            raise PatriotError(f"--init-backbone: {task.name} cannot start from another model's backbone")
        start_from_backbone(model, config.init_backbone)
    parameters = [p for p in model.parameters() if p.requires_grad]
    optimizer = torch.optim.AdamW(parameters, lr=config.lr, weight_decay=config.weight_decay)
    n = len(task.train_set)
    if n == 0:
        raise PatriotError(f"no training samples for {task.name} in the data")
    balance = sampling_factors(task, config)
    factors = None if balance is None else balance.factors
    if balance is not None:
        print(f"train {task.name}: repeat factors {json.dumps(balance.summary())}", file=sys.stderr)

    def batches_of(epoch: int) -> list[list[tuple[int, ...]]]:
        return epoch_keys(n, config.batch_size, config.seed, epoch, factors)

    # epochs differ in length under repeat factors (stochastic rounding): the schedule counts each
    schedule_steps = sum(len(batches_of(e)) for e in range(config.epochs))  # independent of max_steps
    total_steps = schedule_steps
    if config.max_steps is not None:
        total_steps = min(total_steps, config.max_steps)
    schedule = WarmupCosine(
        schedule_steps, min(config.warmup_steps, schedule_steps // 5 + 1), config.final_lr_fraction
    )
    scheduler = torch.optim.lr_scheduler.LambdaLR(optimizer, schedule)
    step, epoch, batch_in_epoch, elapsed = 0, 0, 0, 0.0
    history: list[dict[str, Any]] = []
    metrics: dict[str, Any] = {}
    if not fresh:
        state = load_checkpoint(out, task.name)
        if state.training is None:
            raise PatriotError(f"{out}: a shipped checkpoint without training state cannot be resumed")
        saved = state.training["config"]
        for key in TrainConfig.RESUME_FIELDS:
            if saved.get(key) != getattr(config, key):
                raise PatriotError(
                    f"{out}: --resume with {key}={getattr(config, key)!r}, but it was trained with {saved.get(key)!r}"
                )
        if state.training.get("model_config") != plain(model_config.to_json()):
            raise PatriotError(f"{out}: --resume with a different {task.name} model configuration")
        load_weights(model, state.state_dict, str(out))
        optimizer.load_state_dict(state.training["optimizer"])
        scheduler.load_state_dict(state.training["scheduler"])
        torch.set_rng_state(state.training["torch_rng"])
        if device.type == "cuda" and state.training.get("cuda_rng"):
            torch.cuda.set_rng_state_all(state.training["cuda_rng"])
        step, epoch = state.training["step"], state.training["epoch"]
        batch_in_epoch, elapsed = state.training["batch_in_epoch"], state.training["elapsed_s"]
        history, metrics = state.history, state.metrics
    log = LogFile(log_path(out))
    if step == 0:
        start = {"event": "start", "task": task.name, "command": command, "config": _config_json(config)}
        if balance is not None:
            start["repeat_factors"] = balance.summary()
        log.write(start)
    else:
        log.write({"event": "resume", "step": step, "epoch": epoch, "command": command})

    def save(final_config: Any = None) -> Checkpoint:
        checkpoint = Checkpoint(
            model_name=task.name,
            config=(final_config or model_config).to_json(),
            state_dict=model.state_dict(),
            command=command,
            metrics=metrics,
            history=history,
            training={
                "config": _config_json(config),
                "model_config": plain(model_config.to_json()),
                "optimizer": optimizer.state_dict(),
                "scheduler": scheduler.state_dict(),
                "torch_rng": torch.get_rng_state(),
                "cuda_rng": torch.cuda.get_rng_state_all() if device.type == "cuda" else [],
                "step": step,
                "epoch": epoch,
                "batch_in_epoch": batch_in_epoch,
                "elapsed_s": elapsed,
                "repeat_factors": None if balance is None else balance.summary(),
                "finished": step >= total_steps or epoch >= config.epochs,
            },
            **task.metadata(),
        )
        save_checkpoint(out, checkpoint)
        return checkpoint

    bar = tqdm(
        total=total_steps,
        initial=step,
        desc=f"train {task.name}",
        unit="step",
        disable=not config.progress,
        file=sys.stderr,
        dynamic_ncols=True,
    )
    last_save, smoothed = time.monotonic(), None
    checkpoint: Checkpoint | None = None
    with stop_on_signals() as stop:
        while step < total_steps and epoch < config.epochs:
            batches = batches_of(epoch)
            keys = batches[batch_in_epoch:]
            loader = DataLoader(
                task.train_set,
                batch_sampler=keys,
                collate_fn=task.collate,
                num_workers=config.workers,
                generator=torch.Generator().manual_seed(config.seed),
            )
            model.train()
            for batch in loader:
                started = time.monotonic()
                loss, parts = task.loss(model, batch, device)
                if not torch.isfinite(loss):
                    raise PatriotError(
                        f"train {task.name}: loss became {float(loss)} at step {step} (lower --lr)"
                    )
                optimizer.zero_grad(set_to_none=True)
                loss.backward()
                torch.nn.utils.clip_grad_norm_(parameters, config.grad_clip)
                optimizer.step()
                scheduler.step()
                step += 1
                batch_in_epoch += 1
                elapsed += time.monotonic() - started
                value = loss.item()
                smoothed = value if smoothed is None else 0.9 * smoothed + 0.1 * value
                bar.update(1)
                bar.set_postfix(loss=f"{smoothed:.4g}", lr=f"{scheduler.get_last_lr()[0]:.2e}", epoch=epoch)
                if step % config.log_every == 0 or step == total_steps:
                    log.write(
                        {
                            "step": step,
                            "epoch": epoch,
                            "loss": round(value, 6),
                            "lr": scheduler.get_last_lr()[0],
                            **_round(parts),
                        }
                    )
                due = (
                    step % config.checkpoint_every == 0
                    or time.monotonic() - last_save > 60 * config.checkpoint_minutes
                )
                if stop.is_set() or step >= total_steps:
                    break
                if due:
                    checkpoint, last_save = save(), time.monotonic()
            if stop.is_set():
                checkpoint = save()
                log.write({"event": "stopped", "step": step})
                bar.close()
                print(f"train {task.name}: stopped at step {step}; continue with --resume", file=sys.stderr)
                return checkpoint
            if batch_in_epoch >= len(batches):
                metrics = {"epoch": epoch, "step": step}
                if config.validate:
                    metrics.update(task.validate(model, device, config.val_limit, config.progress))
                history.append(metrics)
                log.write({"event": "epoch", **metrics})
                bar.write(f"epoch {epoch}: " + ", ".join(f"{k}={v}" for k, v in metrics.items()))
                epoch, batch_in_epoch = epoch + 1, 0
            checkpoint, last_save = save(), time.monotonic()
    bar.close()
    if config.validate and metrics.get("step") != step:  # stopped by max_steps inside an epoch
        metrics = {
            "epoch": epoch,
            "step": step,
            **task.validate(model, device, config.val_limit, config.progress),
        }
        history.append(metrics)
        log.write({"event": "epoch", **metrics})
        checkpoint = save()
    final = task.final_config(model_config, metrics)
    if final != model_config:
        checkpoint = save(final)
    if checkpoint is None:  # resumed a run that had already finished: nothing new to train
        checkpoint = save(final)
    log.write({"event": "done", "step": step, "metrics": metrics})
    return checkpoint


def _config_json(config: TrainConfig) -> dict[str, Any]:
    return asdict(config)


def _round(values: dict[str, float]) -> dict[str, float]:
    return {k: round(float(v), 6) for k, v in values.items()}


def default_threads() -> int:
    """Torch intra-op threads for CPU training: ``PATRIOT_THREADS`` or all cores."""
    return int(os.environ.get("PATRIOT_THREADS", os.cpu_count() or 1))
