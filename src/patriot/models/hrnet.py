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


def heatmap_loss(predicted: torch.Tensor, target: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """Per-keypoint weighted mean squared error (the HRNet loss): predicted/target (n, k, h, w),
    weights (n, k) (0 for keypoints not learnt)."""
    per_keypoint = ((predicted - target) ** 2).mean(dim=(2, 3))
    return (per_keypoint * weights).sum() / weights.sum().clamp(min=1.0)
