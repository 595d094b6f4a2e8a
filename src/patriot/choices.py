"""The values of the string options, in one place: each a ``Literal`` type (what the functions
take) with the tuple of its values (what they check and what ``argparse`` offers as ``choices``).
Plain data with no heavy imports, so that the commands can list them without loading torch.
The network runtime's (``torch``, ``onnx``) are :data:`patriot.runtime.Runtime`."""

from __future__ import annotations

from typing import Literal, get_args

Solver = Literal["deck", "pnp-svd"]
"""How a keypoint pipeline solves poses (``--solver``): one deck-constrained solve over every
camera's keypoints, or the paper's per-camera PnP + SVD alignment fused by covariance."""
SOLVERS: tuple[Solver, ...] = get_args(Solver)
DEFAULT_SOLVER: Solver = (
    "deck"  # the deck-constrained solve beats PnP+SVD in `patriot eval` (docs/results.md)
)

Grouping = Literal["network", "deck"]
"""Who says which decoded keypoints make an aircraft in the bottom-up pipelines (``--grouping``):
the network's own association, or the aircraft model on the deck."""
GROUPINGS: tuple[Grouping, ...] = get_args(Grouping)
DEFAULT_GROUPING: Grouping = "deck"

Refinement = Literal["dark", "quadratic", "argmax"]
"""How a heatmap peak is refined to sub-cell precision (:class:`patriot.data.codecs.HeatmapCodec`)."""
REFINEMENTS: tuple[Refinement, ...] = get_args(Refinement)

FromCheckpoint = Literal["checkpoint"]
"""A bottom-up decoder's instance selection taken from its checkpoint's config (the options its
validation chose), the other choices being explicit options or none."""
FROM_CHECKPOINT: FromCheckpoint = "checkpoint"

ConfidenceLoss = Literal["balanced", "focal"]
"""The PifPaf field confidence loss (``patriot train pifpaf --confidence-loss``)."""
CONFIDENCE_LOSS_NAMES: tuple[ConfidenceLoss, ...] = get_args(ConfidenceLoss)

HeatmapLoss = Literal["mse", "balanced"]
"""The HigherHRNet heatmap loss (``patriot train higherhrnet --heatmap-loss``)."""
HEATMAP_LOSS_NAMES: tuple[HeatmapLoss, ...] = get_args(HeatmapLoss)

TagPush = Literal["hinge", "exp"]
"""The push between instances' associative-embedding tags (``--tag-push``)."""
PUSH_LOSSES: tuple[TagPush, ...] = get_args(TagPush)

PixelConvention = Literal["coco", "spec"]
"""Where an imported dataset puts pixel (0, 0) (``patriot import --pixel-convention``): COCO's
corner of the top-left pixel, or SPEC 1's centre of it."""
PIXEL_CONVENTIONS: tuple[PixelConvention, ...] = get_args(PixelConvention)
