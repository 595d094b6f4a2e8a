"""The people detector's stage in the top-down pipelines: where its weights are present
(``people.pt`` in :func:`patriot.pipelines.weights.weights_dir`, or a given checkpoint), the
pipelines' person boxes come from it (:mod:`patriot.models.people`: a stride-4 centre heatmap on
the whole frame at 960 px wide, made for crew 6–50 px tall), and so do the vehicle boxes of every
vehicle class its checkpoint has (``PeopleConfig.classes``, e.g. tractor, fuel_truck,
spotting_dolly: the same pass, one heatmap channel each); the Faster R-CNN detector's
(:class:`patriot.pipelines.topdown.DetectorStage`) boxes of those classes are then dropped, and
the aircraft (and any class the people detector lacks) still come from it. Without the file the
detector's own person and vehicle boxes stay.

The stage runs on :data:`PEOPLE_RUNTIME` whatever the pipeline's runtime, one batch of the time
step's cameras; ``load_people_stage(..., runtime="onnx")`` runs it on ONNX Runtime instead (an
export of the checkpoint made once into the ONNX cache and checked against torch,
:class:`patriot.runtime.networks.OnnxNetwork`, whose graph takes frames of any size; ``patriot
export people`` writes one). Its person score threshold is the one its training set from
validation (``PeopleConfig.score_threshold``) unless one is given; each vehicle class keeps its own
from validation (``PeopleConfig.class_score_thresholds``).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from patriot.errors import PatriotError
from patriot.models.checkpoint import load_checkpoint, load_model
from patriot.models.people import PERSON, PeopleConfig, PeopleNet, detect_people
from patriot.pipelines.weights import weights_dir
from patriot.records import Detections
from patriot.runtime import Runtime

# Where the pipelines run the people detector. torch: with it `patriot live` hrnet at 960×540 made
# 1.56 steps/s (glass to board p95 1.37 s), with ONNX Runtime 0.90 (p95 1.72 s), the same quiet
# 2-core machine and code otherwise (`benchmarks/live.py`), although alone, on a loaded machine, the
# ONNX graph takes half of torch's time (`benchmarks/people_runtime.py`).
PEOPLE_RUNTIME: Runtime = "torch"
TRAIN_COMMAND = "patriot train people --data DIR --out runs/people.pt --export src/patriot/weights/people.pt"


@dataclass
class PeopleStage:
    """The people detector over a time step's images: person boxes above ``score_threshold`` and
    the boxes of its other ``classes`` each above its own validated threshold
    (``config.thresholds()``), in each image's pixels; ``last_seconds`` its own clock; ``weights``
    the file it came from."""

    model: PeopleNet  # or its ONNX Runtime stand-in, called alike
    config: PeopleConfig
    device: torch.device
    score_threshold: float
    weights: str = ""
    last_seconds: float = 0.0

    @property
    def classes(self) -> tuple[str, ...]:
        """The classes whose boxes come from this stage (person first)."""
        return tuple(self.config.classes)

    def thresholds(self) -> tuple[float, ...]:
        """The score each class needs, in ``classes`` order (the person's ``score_threshold``)."""
        return tuple(
            float(self.score_threshold) if name == PERSON else threshold
            for name, threshold in zip(self.config.classes, self.config.thresholds(), strict=True)
        )

    def __call__(self, images: dict[str, np.ndarray]) -> dict[str, Detections]:
        start = time.perf_counter()
        found = detect_people(self.model, self.config, images, self.device, self.thresholds())
        self.last_seconds = time.perf_counter() - start
        return found


def people_weights(given: str | Path | None) -> Path | None:
    """``given`` (a missing file is a one-line error), else ``people.pt`` in :func:`weights_dir`
    when it is there, else None (the detector's own person boxes)."""
    if given is not None:
        path = Path(given)
        if not path.is_file():
            raise PatriotError(f"no people detector weights at {path}; make them with `{TRAIN_COMMAND}`")
        return path
    path = weights_dir() / "people.pt"
    return path if path.is_file() else None


def load_people_stage(
    given: str | Path | None,
    device: torch.device,
    score_threshold: float | None = None,
    runtime: Runtime = "torch",
) -> PeopleStage | None:
    """The stage from ``given`` or the shipped ``people.pt`` on ``runtime`` (``onnx``: ONNX Runtime
    on the CPU); None where there is neither."""
    path = people_weights(given)
    if path is None:
        return None
    if score_threshold is not None and not 0.0 < score_threshold < 1.0:
        raise PatriotError(f"people score threshold {score_threshold!r}: must be in (0, 1)")
    if runtime == "onnx":
        from patriot.runtime.networks import OnnxNetwork

        saved = load_checkpoint(path, "people")
        model = OnnxNetwork("people", path, saved, None)
        device = torch.device("cpu")
    else:
        model, saved = load_model(path, "people", device)
    config = saved.model_config()
    threshold = config.score_threshold if score_threshold is None else float(score_threshold)
    return PeopleStage(model, config, device, threshold, weights=str(path.resolve()))


def replace_people(ground: Detections, people: Detections, classes: Sequence[str] = (PERSON,)) -> Detections:
    """One camera's ground detections with its boxes of ``classes`` (the people detector's classes)
    replaced by the people detector's."""
    others = ground[np.array([c not in classes for c in ground.class_names], dtype=bool)]
    return Detections(
        ground.camera,
        np.concatenate([others.boxes, people.boxes]),
        np.concatenate([others.confidence, people.confidence]),
        [*others.class_names, *people.class_names],
    )
