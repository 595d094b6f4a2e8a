"""Instance selection after a bottom-up decoder: which decoded aircraft are kept.

The greedy CIF/CAF decoder (:mod:`patriot.data.fields_decoder`) grows an instance from every seed
the occupancy map leaves free, once per class (the CIF is per class, the CAF shared). A network
whose fields are not sharp leaves many seeds on one aircraft, and each grows a fragment or a
scrambled copy; and every class decodes the same aircraft again. Before this stage the first
CPU-trained ``pifpaf`` gave 74 instances a camera frame on the built-in two-aircraft scenario
(21 with ≥ 4 keypoints) and 57 per validation frame of ``runs/data/val`` for 5.2 labelled aircraft.

Selection, after OpenPifPaf (Kreiss et al., 2021):

- **score** = the sum of the keypoint confidences / the number of keypoint types (the paper's
  instance score: a fragment scores by the fraction of the aircraft it covers, not by how sure
  its few keypoints are; the decoder's own score is the mean over the found keypoints);
- keep instances with ≥ ``min_keypoints`` keypoints and score ≥ ``min_score``;
- non-maximum suppression over **all classes together** (the class is the CIF's guess, the
  aircraft is one): best score first, an instance whose keypoint box has IoU ≥ ``nms_iou`` with a
  kept one's is dropped;
- at most ``max_instances`` an image.

Defaults from the validation set (``runs/data/val``, 114 frames, 596 aircraft with ≥ 4 visible
keypoints, the 10-epoch CPU network ``pifpaf-cpu1``; an instance is right when its keypoint box has
IoU ≥ 0.3 with a labelled aircraft's, one to one): no selection 0.76 recall at 56.5 false instances
a frame (F1 0.12); NMS alone 0.67 / 30.4 (0.18); with min_score 0.5: 0.63 / 9.1 (0.38), 0.7:
0.59 / 6.3 (0.43), 0.75: 0.58 / 5.6 (0.44), 0.8: 0.55 / 4.9 (0.45), 0.85: 0.38 / 3.5 (0.38); NMS
IoU 0.3-0.5 within 0.01 F1 of each other. min_score is that network's: each training's
validation now sweeps it the same way and the checkpoint keeps the best F1's
(:mod:`patriot.training.selection_sweep`, ``PifPafConfig.selection_min_score``), as a network
with other confidences (a sharper one, or the focal loss's lower ones) needs its own.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torchvision

from patriot.choices import FROM_CHECKPOINT, FromCheckpoint


@dataclass(frozen=True)
class SelectionOptions:
    """min_keypoints: found keypoints an instance needs; min_score: the least instance score
    (:func:`instance_scores`, in [0, 1]); nms_iou: keypoint-box IoU at which the lower-scoring
    of two instances (any classes) goes; max_instances: the most kept in one image."""

    min_keypoints: int = 4
    min_score: float = 0.75
    nms_iou: float = 0.4
    max_instances: int = 40


def instance_scores(confidence: np.ndarray) -> np.ndarray:
    """(n, k) keypoint confidences (0 = not found) → (n,) the sum over the k types / k."""
    confidence = np.asarray(confidence, dtype=float)
    if confidence.size == 0:
        return np.zeros(len(confidence))
    return np.clip(confidence, 0.0, None).sum(axis=1) / confidence.shape[1]


def keypoint_boxes(keypoints: np.ndarray, confidence: np.ndarray) -> np.ndarray:
    """(n, k, 2) px, (n, k) → (n, 4) x0, y0, x1, y1 of each instance's found keypoints (NaN for
    an instance with none)."""
    boxes = np.full((len(keypoints), 4), np.nan)
    for i, (xy, conf) in enumerate(zip(keypoints, confidence, strict=True)):
        found = xy[(conf > 0) & np.isfinite(xy).all(axis=1)]
        if len(found):
            boxes[i] = [*found.min(axis=0), *found.max(axis=0)]
    return boxes


def box_iou(box: np.ndarray, others: np.ndarray) -> np.ndarray:
    """IoU of one box (4,) with boxes (m, 4), all x0, y0, x1, y1 px → (m,)
    (:func:`torchvision.ops.box_iou`); a side shorter than one pixel is widened to one pixel about
    its centre first, so that a box of collinear keypoints still has an area."""
    boxes = torch.as_tensor(
        np.vstack([np.reshape(box, (1, 4)), np.reshape(others, (-1, 4))]), dtype=torch.float64
    )
    centre, size = (boxes[:, :2] + boxes[:, 2:]) / 2, (boxes[:, 2:] - boxes[:, :2]).clamp(min=1.0)
    boxes = torch.cat([centre - size / 2, centre + size / 2], dim=1)
    return torchvision.ops.box_iou(boxes[:1], boxes[1:])[0].numpy()


def select_indices(keypoints: np.ndarray, confidence: np.ndarray, options: SelectionOptions) -> np.ndarray:
    """Keypoints (n, k, 2) px and confidences (n, k) → the kept instances' indices, best score first."""
    scores = instance_scores(confidence)
    found = (np.asarray(confidence) > 0).sum(axis=1) if len(confidence) else np.zeros(0, int)
    candidates = np.nonzero((found >= options.min_keypoints) & (scores >= options.min_score))[0]
    candidates = candidates[np.argsort(-scores[candidates], kind="stable")]
    boxes = keypoint_boxes(keypoints, confidence)
    kept: list[int] = []
    for i in candidates:
        if len(kept) >= options.max_instances:
            break
        if kept and (box_iou(boxes[i], boxes[kept]) >= options.nms_iou).any():
            continue
        kept.append(int(i))
    return np.array(kept, dtype=int)


def check_selection(selection: SelectionOptions | FromCheckpoint | None) -> None:
    """Raise a one-line ValueError unless ``selection`` is options, None or ``FROM_CHECKPOINT``."""
    if isinstance(selection, str) and selection != FROM_CHECKPOINT:
        raise ValueError(
            f"instance selection must be SelectionOptions, None or {FROM_CHECKPOINT!r}, got {selection!r}"
        )


def chosen_selection(
    config: Any, selection: SelectionOptions | FromCheckpoint | None
) -> SelectionOptions | None:
    """The options a decoder selects with: ``config.selection`` for ``FROM_CHECKPOINT``, else
    ``selection`` itself (None: no selection)."""
    check_selection(selection)
    return config.selection if selection == FROM_CHECKPOINT else selection


def select_instances(instances: Any, options: SelectionOptions | None = None) -> Any:
    """An :class:`~patriot.models.pifpaf.Instances` → the kept ones (:func:`select_indices`), best
    first, with ``scores`` replaced by :func:`instance_scores`."""
    options = options or SelectionOptions()
    keep = select_indices(instances.keypoints, instances.confidence, options)
    return dataclasses.replace(
        instances,
        classes=[instances.classes[i] for i in keep],
        keypoints=instances.keypoints[keep],
        confidence=instances.confidence[keep],
        scores=instance_scores(instances.confidence[keep]),
    )
