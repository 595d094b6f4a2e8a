"""Pipeline name → builder. The names are SPEC 5's ``--pipeline`` values."""

from __future__ import annotations

import inspect
from collections.abc import Callable
from functools import partial
from typing import Any

from patriot.choices import DEFAULT_SOLVER, SOLVERS, Solver
from patriot.errors import PatriotError
from patriot.pipelines.base import Pipeline
from patriot.pipelines.oracle import OraclePipeline
from patriot.pipelines.weights import weights_dir
from patriot.runtime import Runtime, check_runtime


def build_oracle(*, solver: Solver = DEFAULT_SOLVER, noise_px: float = 0.5, seed: int = 0) -> Pipeline:
    return OraclePipeline(noise_px=noise_px, solver=solver, seed=seed)


def hrnet_builder() -> Callable[..., Pipeline]:
    from patriot.pipelines.hrnet import build_hrnet_pipeline  # torch loads only when used

    return build_hrnet_pipeline


def encdec_builder() -> Callable[..., Pipeline]:
    from patriot.pipelines.encdec import build_encdec_pipeline

    return build_encdec_pipeline


def higherhrnet_builder() -> Callable[..., Pipeline]:
    from patriot.pipelines.bottomup import build_bottomup_pipeline

    return partial(build_bottomup_pipeline, "higherhrnet")


def pifpaf_builder() -> Callable[..., Pipeline]:
    from patriot.pipelines.bottomup import build_bottomup_pipeline

    return partial(build_bottomup_pipeline, "pifpaf")


# Pipeline name → a function giving its builder (importing the pipeline's module only then).
BUILDERS: dict[str, Callable[[], Callable[..., Pipeline]]] = {
    "oracle": lambda: build_oracle,
    "hrnet": hrnet_builder,
    "encdec": encdec_builder,
    "higherhrnet": higherhrnet_builder,
    "pifpaf": pifpaf_builder,
}

# The options the verbs pass to whichever pipeline they run (`patriot track` all of them, `live`
# noise_px and outline, `eval` outline and grouping): a pipeline whose builder does not declare
# one is built without it. Any other option must be one its builder declares.
SHARED_OPTIONS = frozenset(
    {
        "solver",
        "runtime",
        "noise_px",
        "seed",
        "checkpoint",
        "detector_checkpoint",
        "people_checkpoint",
        "outline",
        "grouping",
        "ground_tiles",
    }
)

BOTTOM_UP_PIPELINES = ("higherhrnet", "pifpaf")  # whole frames, no detector; a choice of grouping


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


def builder_options(builder: Callable[..., Pipeline]) -> list[str]:
    """The keyword options ``builder`` declares, in its order."""
    kinds = (inspect.Parameter.KEYWORD_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    return [p.name for p in inspect.signature(builder).parameters.values() if p.kind in kinds]


def build_pipeline(
    name: str, *, solver: str | None = None, runtime: Runtime | None = None, **options: Any
) -> Pipeline:
    """Build a pipeline by its SPEC name; an unknown name, solver, runtime or option is a one-line
    error. ``runtime`` runs the networks on torch or ONNX Runtime (default
    :data:`patriot.runtime.DEFAULT_RUNTIME`; the oracle has none). The builder gets the options it
    declares; of the others, those in :data:`SHARED_OPTIONS` are dropped."""
    if name not in BUILDERS:
        raise PatriotError(f"unknown pipeline {name!r} (available: {', '.join(BUILDERS)})")
    solver = solver or DEFAULT_SOLVER
    if solver not in SOLVERS:
        raise PatriotError(f"unknown solver {solver!r} (choose from {', '.join(SOLVERS)})")
    options = {"solver": solver, "runtime": check_runtime(runtime), **options}
    builder = BUILDERS[name]()
    declared = builder_options(builder)
    unknown = [option for option in options if option not in declared and option not in SHARED_OPTIONS]
    if unknown:
        raise PatriotError(
            f"the {name} pipeline has no option {unknown[0]!r} (its options: {', '.join(declared)})"
        )
    return builder(**{option: value for option, value in options.items() if option in declared})
