"""Top-down keypoint network: timm's HRNet (``hrnet_w18_small_v2``, from scratch) with a heatmap head.

timm's ``features_only=True, feature_location=''`` gives HRNet's raw parallel branches (18, 36, 72,
144 channels at strides 4, 8, 16, 32 for w18). The head is HRNetV2's (Sun et al., *High-Resolution
Representations for Labeling Pixels and Regions*, 2019): every branch upsampled to stride 4,
concatenated, a 1×1 conv + BN + ReLU, then a 1×1 conv to one heatmap per keypoint. Targets and
decoding live in :mod:`patriot.data.codecs` (stride 4 there too).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import timm
import torch
import torch.nn.functional as F
from torch import nn

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)


@dataclass(frozen=True)
class HRNetConfig:
    """What builds the network (stored in its checkpoint). input_size is the crop (width, height)."""

    num_keypoints: int = 17
    input_size: tuple[int, int] = (256, 256)
    backbone: str = "hrnet_w18_small_v2"
    sigma: float = 2.0
    stride: int = 4

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> HRNetConfig:
        values = dict(data)
        values["input_size"] = tuple(values["input_size"])
        return cls(**values)


class Normalize(nn.Module):
    """RGB in [0, 1] → ImageNet-normalised (kept in the model so callers pass plain images)."""

    def __init__(self) -> None:
        super().__init__()
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1), persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1), persistent=False)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return (images - self.mean) / self.std


def hrnet_backbone(name: str, stride: int) -> nn.Module:
    """A timm HRNet's raw branches (``features_only``, no weights), checked to start at ``stride``."""
    backbone = timm.create_model(
        name, pretrained=False, features_only=True, feature_location="", out_indices=(1, 2, 3, 4)
    )
    reductions = backbone.feature_info.reduction()
    if reductions[0] != stride:
        raise ValueError(f"{name}: highest-resolution branch at stride {reductions[0]}, not {stride}")
    return backbone


def concat_branches(branches: list[torch.Tensor]) -> torch.Tensor:
    """HRNetV2 representation: every branch upsampled to the first one's size, concatenated."""
    size = branches[0].shape[-2:]
    upsampled = [F.interpolate(b, size=size, mode="bilinear", align_corners=False) for b in branches[1:]]
    return torch.cat([branches[0], *upsampled], dim=1)


class HRNetKeypoints(nn.Module):
    """(n, 3, H, W) RGB crops in [0, 1] → (n, k, H/4, W/4) heatmaps."""

    def __init__(self, config: HRNetConfig):
        super().__init__()
        self.config = config
        self.normalize = Normalize()
        self.backbone = hrnet_backbone(config.backbone, config.stride)
        channels = sum(self.backbone.feature_info.channels())
        self.head = nn.Sequential(
            nn.Conv2d(channels, channels, 1, bias=False),
            nn.BatchNorm2d(channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(channels, config.num_keypoints, 1),
        )

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.head(concat_branches(self.backbone(self.normalize(images))))


def soft_argmax(heatmaps: torch.Tensor, beta: float = 20.0) -> torch.Tensor:
    """(n, k, h, w) heatmaps → (n, k, 2) expected (x, y) cell under softmax(beta · heatmap): the
    integral-regression read-out (Sun et al., *Integral Human Pose Regression*, 2018). With peaks
    near 1 and background near 0, beta = 20 puts nearly all the weight on the peak."""
    n, k, h, w = heatmaps.shape
    probability = torch.softmax(beta * heatmaps.float().reshape(n, k, h * w), dim=-1).reshape(n, k, h, w)
    xs = torch.arange(w, device=heatmaps.device, dtype=probability.dtype)
    ys = torch.arange(h, device=heatmaps.device, dtype=probability.dtype)
    return torch.stack([(probability.sum(2) * xs).sum(-1), (probability.sum(3) * ys).sum(-1)], dim=-1)


def coordinate_loss(predicted: torch.Tensor, cells: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Weighted L1 distance (cells) between :func:`soft_argmax` of the predicted heatmaps
    (n, k, h, w) and the true keypoints ``cells`` (n, k, 2), weights (n, k). Unlike the heatmap
    MSE, whose all-zero prediction is a long plateau for a network trained from scratch, it pulls
    every keypoint's mass towards the truth from the first step."""
    error = (soft_argmax(predicted) - cells).abs().sum(-1)
    return (error * weights).sum() / weights.sum().clamp(min=1.0)


def heatmap_loss(predicted: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Per-keypoint weighted mean squared error (the HRNet loss): predicted/target (n, k, h, w),
    weights (n, k) (0 for keypoints not learnt)."""
    per_keypoint = ((predicted - target) ** 2).mean(dim=(2, 3))
    return (per_keypoint * weights).sum() / weights.sum().clamp(min=1.0)


def copy_topdown_trunk(
    own: dict[str, torch.Tensor], topdown: dict[str, torch.Tensor], neck: str
) -> list[str]:
    """Copy a trained :class:`HRNetKeypoints`' backbone and its head's 1×1 conv + BN (``head.0``,
    ``head.1``) into the ``state_dict`` ``own`` of a network built on the same backbone whose
    ``neck`` (a prefix such as ``"fuse."``: a Sequential of conv, BN, ReLU) takes the same
    concatenated branches. Returns the names written; a shape mismatch or a backbone tensor
    missing on either side raises ValueError. A ``state_dict``'s tensors share the model's
    storage, so copying into them is the load (the bottom-up ``--init-backbone``)."""
    copied: list[str] = []
    for name, value in topdown.items():
        if name.startswith("backbone."):
            target = name
        elif name.startswith(("head.0.", "head.1.")):
            target = neck + name.removeprefix("head.")
        else:
            continue
        if target not in own:
            raise ValueError(f"{name}: no {target} here")
        copy_into(own, target, value)
        copied.append(target)
    missing = [n for n in own if n.startswith("backbone.") and n not in copied]
    if missing:
        raise ValueError(f"top-down weights lack {missing[0]}")
    return copied


def copy_into(own: dict[str, torch.Tensor], name: str, value: torch.Tensor, rows=None) -> None:
    """``own[name][rows] = value`` (all of it when ``rows`` is None), checking the shapes."""
    target = own[name] if rows is None else own[name][rows]
    if target.shape != value.shape:
        raise ValueError(f"{name}: top-down {tuple(value.shape)}, here {tuple(target.shape)}")
    target.copy_(value.to(target.dtype))


def topdown_heatmap_conv(
    topdown: dict[str, torch.Tensor], num_keypoints: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """The top-down head's last conv (``head.3``): weight (k, c, 1, 1), bias (k,), checked to
    have ``num_keypoints`` rows."""
    weight, bias = topdown["head.3.weight"], topdown["head.3.bias"]
    if weight.shape[0] != num_keypoints:
        raise ValueError(f"top-down head has {weight.shape[0]} keypoints, here {num_keypoints}")
    return weight, bias
