"""The encoder-decoder (the paper's in-house network): a convolutional autoencoder whose code also
feeds a yaw head of overlapping bins plus an in-bin offset per bin (targets in
:class:`patriot.data.codecs.YawBinCodec`), and — our addition — the crop position of the aircraft's
reference point (its model origin on the deck, the ground point SPEC 1 poses refer to), so the
pipeline can intersect that point's ray with the deck instead of the box centre's.

The paper's three weighted losses (:func:`encdec_loss`): image reconstruction (MSE), bin
classification (cross entropy on the nearest bin) and offset regression (smooth L1 on every bin
that covers the yaw); plus smooth L1 on the reference point.
The reconstruction error of a crop is turned into a confidence by :func:`reconstruction_confidence`:
a crop unlike the training aircraft reconstructs badly.
"""

from __future__ import annotations

import itertools
from dataclasses import asdict, dataclass

import torch
import torch.nn.functional as F
from torch import nn

from patriot.models.hrnet import Normalize


@dataclass(frozen=True)
class EncDecConfig:
    """What builds the network (stored in its checkpoint). input_size: square crop side in pixels;
    channels: encoder widths, one stride-2 stage each; code_channels: depth of the code map;
    loss_weights: reconstruction, bin, offset, reference point; reconstruction_scale: the typical
    reconstruction MSE, reference_sigma_px: the reference point's σ per axis in crop pixels (both
    set from validation after training; checkpoints from before the latter have the default)."""

    input_size: int = 128
    channels: tuple[int, ...] = (32, 64, 128, 256)
    code_channels: int = 32
    hidden: int = 256
    num_bins: int = 8
    overlap: float = 0.5
    loss_weights: tuple[float, float, float, float] = (1.0, 1.0, 2.0, 2.0)
    reconstruction_scale: float = 0.01
    reference_sigma_px: float = 3.0

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> EncDecConfig:
        values = dict(data)
        values["channels"] = tuple(values["channels"])
        values["loss_weights"] = tuple(values["loss_weights"])
        return cls(**values)


def _stage(c_in: int, c_out: int, down: bool) -> nn.Sequential:
    conv = (
        nn.Conv2d(c_in, c_out, 3, stride=2, padding=1, bias=False)
        if down
        else nn.ConvTranspose2d(c_in, c_out, 4, stride=2, padding=1, bias=False)
    )
    return nn.Sequential(
        conv,
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
        nn.Conv2d(c_out, c_out, 3, padding=1, bias=False),
        nn.BatchNorm2d(c_out),
        nn.ReLU(inplace=True),
    )


class EncoderDecoder(nn.Module):
    """(n, 3, S, S) RGB crops in [0, 1] → dict of "reconstruction" (n, 3, S, S) in [0, 1],
    "bin_logits" (n, B), "bin_offsets" (n, B) in [-1, 1], "reference" (n, 2): the reference point
    in crop coordinates normalised so the crop spans [-1, 1], "code" (n, C, S/2^m, S/2^m)."""

    def __init__(self, config: EncDecConfig):
        super().__init__()
        self.config = config
        self.normalize = Normalize()
        widths = [3, *config.channels]
        self.encoder = nn.Sequential(*[_stage(a, b, True) for a, b in itertools.pairwise(widths)])
        self.to_code = nn.Conv2d(widths[-1], config.code_channels, 1)
        self.from_code = nn.Sequential(nn.Conv2d(config.code_channels, widths[-1], 1), nn.ReLU(inplace=True))
        ups = list(reversed(widths[1:]))
        self.decoder = nn.Sequential(
            *[_stage(a, b, False) for a, b in itertools.pairwise(ups)],
            nn.ConvTranspose2d(ups[-1], 3, 4, stride=2, padding=1),
        )
        code_side = config.input_size // 2 ** len(config.channels)
        self.yaw_head = nn.Sequential(
            nn.Flatten(),
            nn.Linear(config.code_channels * code_side**2, config.hidden),
            nn.ReLU(inplace=True),
            nn.Linear(config.hidden, 2 * config.num_bins + 2),
        )

    def forward(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        code = self.to_code(self.encoder(self.normalize(images)))
        reconstruction = torch.sigmoid(self.decoder(self.from_code(code)))
        yaw = self.yaw_head(code)
        bins = self.config.num_bins
        return {
            "reconstruction": reconstruction,
            "bin_logits": yaw[:, :bins],
            "bin_offsets": torch.tanh(yaw[:, bins : 2 * bins]),
            "reference": yaw[:, 2 * bins :],
            "code": code,
        }


def encdec_loss(
    outputs: dict[str, torch.Tensor],
    images: torch.Tensor,
    targets: dict[str, torch.Tensor],
    weights: tuple[float, float, float, float],
) -> tuple[torch.Tensor, dict[str, float]]:
    """Weighted sum of reconstruction MSE, bin cross entropy, covered-bin offset smooth-L1 and
    reference-point smooth-L1. images (n, 3, S, S) in [0, 1]; targets: "label" (n,) int,
    "covered"/"offset" (n, B), "reference" (n, 2) (see :class:`EncoderDecoder`). Returns (loss, parts)."""
    reconstruction = F.mse_loss(outputs["reconstruction"], images)
    classification = F.cross_entropy(outputs["bin_logits"], targets["label"])
    per_bin = F.smooth_l1_loss(outputs["bin_offsets"], targets["offset"], reduction="none", beta=0.1)
    covered = targets["covered"]
    regression = (per_bin * covered).sum() / covered.sum().clamp(min=1.0)
    reference = F.smooth_l1_loss(outputs["reference"], targets["reference"], beta=0.05)
    w_rec, w_cls, w_off, w_ref = weights
    loss = w_rec * reconstruction + w_cls * classification + w_off * regression + w_ref * reference
    parts = {
        "rec": reconstruction.item(),
        "cls": classification.item(),
        "off": regression.item(),
        "ref": reference.item(),
    }
    return loss, parts


def reconstruction_confidence(
    outputs: dict[str, torch.Tensor], images: torch.Tensor, scale: float
) -> torch.Tensor:
    """(n,) confidence in (0, 1]: exp(−MSE / (2·scale)) per crop, ``scale`` the typical MSE."""
    mse = ((outputs["reconstruction"] - images) ** 2).mean(dim=(1, 2, 3))
    return torch.exp(-mse / (2.0 * max(scale, 1e-8)))
