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
import math
from dataclasses import asdict, dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from patriot.models.hrnet import Normalize


@dataclass(frozen=True)
class EncDecConfig:
    """What builds the network (stored in its checkpoint). input_size: square crop side in pixels;
    channels: encoder widths, one stride-2 stage each; code_channels: depth of the code map;
    loss_weights: reconstruction, bin, offset, reference point; reconstruction_scale: the typical
    reconstruction MSE, reference_sigma_px: the reference point's σ per axis in crop pixels,
    yaw_sigma_deg: the yaw σ of a crop of confidence 1 (the pipeline divides it by the crop's
    confidence); all three set from validation after training (:func:`calibrated_sigmas`;
    checkpoints from before a field have its default)."""

    input_size: int = 128
    channels: tuple[int, ...] = (32, 64, 128, 256)
    code_channels: int = 32
    hidden: int = 256
    num_bins: int = 8
    overlap: float = 0.5
    loss_weights: tuple[float, float, float, float] = (1.0, 1.0, 2.0, 2.0)
    reconstruction_scale: float = 0.01
    reference_sigma_px: float = 3.0
    yaw_sigma_deg: float = 3.0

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


def reconstruction_mse(outputs: dict[str, torch.Tensor], images: torch.Tensor) -> torch.Tensor:
    """(n,) mean squared error of each crop's reconstruction against the (n, 3, h, w) input."""
    return ((outputs["reconstruction"] - images) ** 2).mean(dim=(1, 2, 3))


def confidence_from_mse(mse: torch.Tensor, scale: float) -> torch.Tensor:
    """(n,) confidence in (0, 1]: exp(−MSE / (2·scale)), ``scale`` the typical MSE."""
    return torch.exp(-mse / (2.0 * max(scale, 1e-8)))


def reconstruction_confidence(
    outputs: dict[str, torch.Tensor], images: torch.Tensor, scale: float
) -> torch.Tensor:
    """(n,) confidence of each crop from its reconstruction error (:func:`confidence_from_mse`)."""
    return confidence_from_mse(reconstruction_mse(outputs, images), scale)


YAW_CONFIDENCE_FLOOR = 0.05  # a crop's yaw σ is yaw_sigma_deg / max(confidence, this)
CALIBRATION_QUANTILE = 0.9
# The Gaussian's 90th percentiles: |e| of a 1-D error (two-sided 90 %, z = 1.645) and the distance
# of a 2-D error with σ per axis (Rayleigh: sqrt(−2 ln 0.1) = 2.146).
_HALF_NORMAL_Q90 = 1.6448536269514722
_RAYLEIGH_Q90 = math.sqrt(-2.0 * math.log(1.0 - CALIBRATION_QUANTILE))


def crop_yaw_confidence(bin_probability: np.ndarray, reconstruction: np.ndarray) -> np.ndarray:
    """A crop's yaw confidence (n,): the chosen bin's probability × the reconstruction confidence."""
    return np.asarray(bin_probability) * np.asarray(reconstruction)


def calibrated_sigmas(
    yaw_errors_deg: np.ndarray, confidences: np.ndarray, reference_errors_px: np.ndarray
) -> dict[str, float]:
    """The pipeline's σs from validation errors, by their 90th percentiles rather than medians:
    the errors are heavy-tailed (flips, far misses), and a σ from the median makes a covariance
    that claims far less than the errors the tracker's gate then meets (its false tracks). The
    tracker's gate must then count these covariances too (``TrackerConfig.gate_on_innovation``):
    gated on the track's alone, a track known to a metre lost detections known to several.

    yaw_errors_deg (n,): |yaw error| in degrees; confidences (n,): each crop's
    :func:`crop_yaw_confidence` (floored at :data:`YAW_CONFIDENCE_FLOOR`, as the pipeline does);
    reference_errors_px (m,): the reference point's distance to truth in crop pixels. Returns
    ``yaw_sigma_deg`` (for a crop of confidence 1: the 90th percentile of |error| × confidence
    over the half-normal's 1.645) and ``reference_sigma_px`` (per axis: the 90th percentile
    distance over the Rayleigh's 2.146)."""
    scaled = np.abs(yaw_errors_deg) * np.maximum(confidences, YAW_CONFIDENCE_FLOOR)
    return {
        "yaw_sigma_deg": float(np.percentile(scaled, 100 * CALIBRATION_QUANTILE)) / _HALF_NORMAL_Q90,
        "reference_sigma_px": float(np.percentile(reference_errors_px, 100 * CALIBRATION_QUANTILE))
        / _RAYLEIGH_Q90,
    }
