"""Loss pieces the bottom-up networks share."""

from __future__ import annotations

import torch


def balanced_mean(per_cell: torch.Tensor, positive: torch.Tensor) -> torch.Tensor:
    """The mean of ``per_cell`` over the ``positive`` cells plus its mean over the others (either
    term left out when it has no cell): a whole frame is > 99 % background, and a plain mean
    makes "nothing anywhere" the cheap answer. Same shapes; ``positive`` boolean."""
    loss = per_cell[~positive].mean() if (~positive).any() else per_cell.new_zeros(())
    if positive.any():
        loss = loss + per_cell[positive].mean()
    return loss
