"""Pipeline name → builder. The names are SPEC 5's ``--pipeline`` values."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from patriot.errors import PatriotError
from patriot.pipelines.base import Pipeline
from patriot.pipelines.oracle import OraclePipeline
from patriot.pipelines.solving import SOLVERS
from patriot.pipelines.weights import weights_dir
from patriot.runtime import Runtime, check_runtime


def build_oracle(*, solver: str = "deck", noise_px: float = 0.5, seed: int = 0, **_: Any) -> Pipeline:
    return OraclePipeline(noise_px=noise_px, solver=solver, seed=seed)


def build_hrnet(**options: Any) -> Pipeline:
    from patriot.pipelines.hrnet import build_hrnet_pipeline  # torch loads only when used

    return build_hrnet_pipeline(**options)


def build_encdec(**options: Any) -> Pipeline:
    from patriot.pipelines.encdec import build_encdec_pipeline

    return build_encdec_pipeline(**options)


def build_higherhrnet(**options: Any) -> Pipeline:
    from patriot.pipelines.bottomup import build_bottomup_pipeline

    return build_bottomup_pipeline("higherhrnet", **options)


def build_pifpaf(**options: Any) -> Pipeline:
    from patriot.pipelines.bottomup import build_bottomup_pipeline

    return build_bottomup_pipeline("pifpaf", **options)


# Add the network pipelines (hrnet, encdec, higherhrnet, pifpaf) here as their checkpoints ship.
BUILDERS: dict[str, Callable[..., Pipeline]] = {
    "oracle": build_oracle,
    "hrnet": build_hrnet,
    "encdec": build_encdec,
    "higherhrnet": build_higherhrnet,
    "pifpaf": build_pifpaf,
}

BOTTOM_UP_PIPELINES = ("higherhrnet", "pifpaf")  # whole frames, no detector; a choice of grouping
DEFAULT_SOLVER = "deck"  # the deck-constrained solve beats PnP+SVD in `patriot eval` (docs/results.md)


# The weight files (under patriot/weights/) each network pipeline needs.
REQUIRED_WEIGHTS: dict[str, tuple[str, ...]] = {
    "hrnet": ("detector", "hrnet"),
    "encdec": ("detector", "encdec"),
    "higherhrnet": ("higherhrnet",),
    "pifpaf": ("pifpaf",),
}


def shipped_pipelines() -> list[str]:
    """The pipelines that can run: the oracle first, then those whose weights are in
    :func:`weights_dir` (the shipped ones, or ``$PATRIOT_WEIGHTS``)."""
    return ["oracle"] + [
        name
        for name, files in REQUIRED_WEIGHTS.items()
        if all((weights_dir() / f"{file}.pt").is_file() for file in files)
    ]


def build_pipeline(
    name: str, *, solver: str | None = None, runtime: Runtime | None = None, **options: Any
) -> Pipeline:
    """Build a pipeline by its SPEC name; an unknown name, solver or runtime is a one-line error.
    ``runtime`` runs the networks on torch or ONNX Runtime (default
    :data:`patriot.runtime.DEFAULT_RUNTIME`; the oracle has none)."""
    if name not in BUILDERS:
        raise PatriotError(f"unknown pipeline {name!r} (available: {', '.join(BUILDERS)})")
    solver = solver or DEFAULT_SOLVER
    if solver not in SOLVERS:
        raise PatriotError(f"unknown solver {solver!r} (choose from {', '.join(SOLVERS)})")
    return BUILDERS[name](solver=solver, runtime=check_runtime(runtime), **options)
