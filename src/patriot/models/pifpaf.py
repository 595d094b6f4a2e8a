"""Bottom-up composite-field network (``pifpaf``): a light backbone with a CIF and a CAF head,
after Kreiss et al., *OpenPifPaf* (2021), written from the paper.

Backbones (``PifPafConfig.backbone``):
- torchvision's ShuffleNetV2 (``weights=None``; timm has no ShuffleNet) through
  :func:`torchvision.models.feature_extraction.create_feature_extractor`: stage 3 (stride 16) and
  stage 4 (stride 32, upsampled) concatenated, a 1×1 conv + BN + ReLU neck. Heads: a 1×1 conv to
  4× the field channels then :class:`torch.nn.PixelShuffle` (2) — OpenPifPaf's sub-pixel
  upsampling — so the fields are at stride 8.
- timm's HRNet (``hrnet_*``, ``pretrained=False``): the HRNetV2 representation at stride 4 (every
  branch upsampled and concatenated, as in :mod:`patriot.models.hrnet`), the same neck, and heads
  straight at stride 4 (``stride=4``) or shuffled to stride 2 (``stride=2``). It is the top-down
  ``hrnet``'s network up to its last conv, so it can start from that trained network
  (:func:`start_from_topdown`, ``patriot train pifpaf --init-backbone``).

Outputs (raw, see :func:`network_fields` for the decoded values):
- ``cif`` (n, C·k, 5, H, W): confidence logit, dx, dy (cells), log b, log scale (cells), per class
  and keypoint.
- ``caf`` (n, e, 9, H, W): confidence logit, dx₁, dy₁, dx₂, dy₂, log b₁, log b₂, log s₁, log s₂ per
  skeleton edge.

Classes: the CIF is per class (an instance's class is the class whose CIF seeded it), the CAF is
shared: association is geometry (which keypoints belong together), the same for every aircraft
type, and a class-agnostic CAF keeps its channels independent of the number of classes. The shared
skeleton is stored in the config (the F/A-18's by default; every class has the SPEC 2 keypoint set).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np
import torch
import torch.nn.functional as F
import torchvision
from torch import nn
from torchvision.models.feature_extraction import create_feature_extractor

from patriot.assets import load_aircraft
from patriot.choices import FROM_CHECKPOINT, ConfidenceLoss, FromCheckpoint
from patriot.data.fields import FieldCodec, Fields
from patriot.data.fields_decoder import DecodeOptions, decode_to_pixels
from patriot.models.hrnet import (
    Normalize,
    concat_branches,
    copy_topdown_trunk,
    hrnet_backbone,
    topdown_heatmap_conv,
)
from patriot.models.instance_selection import (
    SelectionOptions,
    chosen_selection,
    select_instances,
)
from patriot.models.losses import balanced_mean

CIF_CHANNELS = 5
CAF_CHANNELS = 9


def _default_skeleton() -> tuple[tuple[int, int], ...]:
    return tuple(tuple(edge) for edge in load_aircraft("fa18").skeleton)


def _default_sigmas() -> tuple[float, ...]:
    return tuple(float(s) for s in load_aircraft("fa18").sigmas)


@dataclass(frozen=True)
class PifPafConfig:
    """What builds the network (stored in its checkpoint). input_size: the full frame (width,
    height) fed to the network, multiples of 32; stride: field cells in input pixels (8 for a
    ShuffleNetV2, 4 or 2 for an HRNet); head_channels: the neck's width (None: the backbone's,
    as in the top-down hrnet's head, which :func:`start_from_topdown` needs).
    selection_min_score: the instance selection's least score, set from validation after training
    (:mod:`patriot.training.selection_sweep`; 0.75, the first CPU network's, for older checkpoints)."""

    classes: tuple[str, ...] = ("fa18",)
    num_keypoints: int = 17
    input_size: tuple[int, int] = (960, 544)
    backbone: str = "shufflenet_v2_x1_0"
    head_channels: int | None = 256
    stride: int = 8
    radius: float = 1.5
    skeleton: tuple[tuple[int, int], ...] = field(default_factory=_default_skeleton)
    sigmas: tuple[float, ...] = field(default_factory=_default_sigmas)
    loss_weights: tuple[float, float, float] = (1.0, 1.0, 0.2)  # confidence, regression, scale
    confidence_loss: ConfidenceLoss = "balanced"  # or "focal" (:func:`pifpaf_loss`)
    selection_min_score: float = 0.75
    train_crop: int = 0  # training on crop × crop windows of the frame at input scale; 0: whole frames

    @property
    def selection(self) -> SelectionOptions:
        """The instance selection this network's pipeline and validation use."""
        return SelectionOptions(min_score=self.selection_min_score)

    def to_json(self) -> dict:
        return asdict(self)

    @classmethod
    def from_json(cls, data: dict) -> PifPafConfig:
        values = dict(data)
        values["classes"] = tuple(values["classes"])
        values["input_size"] = tuple(values["input_size"])
        values["skeleton"] = tuple(tuple(e) for e in values["skeleton"])
        values["sigmas"] = tuple(values["sigmas"])
        values["loss_weights"] = tuple(values["loss_weights"])
        return cls(**values)


class PifPaf(nn.Module):
    """(n, 3, H, W) RGB in [0, 1] → {"cif": (n, C·k, 5, H/s, W/s), "caf": (n, e, 9, H/s, W/s)},
    s = ``config.stride``."""

    def __init__(self, config: PifPafConfig):
        super().__init__()
        self.config = config
        self.normalize = Normalize()
        if config.backbone.startswith("shufflenet_v2"):
            trunk = getattr(torchvision.models, config.backbone)(weights=None)
            self.backbone = create_feature_extractor(trunk, {"stage3": "s16", "stage4": "s32"})
            with torch.no_grad():  # the two stages' widths, from a probe pass
                probe = self.backbone(torch.zeros(1, 3, 64, 64))
            channels, backbone_stride = probe["s16"].shape[1] + probe["s32"].shape[1], 16
        elif config.backbone.startswith("hrnet"):
            self.backbone = hrnet_backbone(config.backbone, 4)
            channels, backbone_stride = sum(self.backbone.feature_info.channels()), 4
        else:
            raise ValueError(
                f"pifpaf backbone must be a torchvision ShuffleNetV2 or a timm HRNet, got {config.backbone!r}"
            )
        self.shuffle = backbone_stride // config.stride  # the heads' sub-pixel upsampling factor
        if self.shuffle not in (1, 2) or self.shuffle * config.stride != backbone_stride:
            allowed = sorted({backbone_stride, backbone_stride // 2})
            raise ValueError(
                f"pifpaf on {config.backbone}: stride must be one of {allowed}, got {config.stride}"
            )
        width = config.head_channels or channels
        self.neck = nn.Sequential(
            nn.Conv2d(channels, width, 1, bias=False),
            nn.BatchNorm2d(width),
            nn.ReLU(inplace=True),
        )
        self.cif_fields = len(config.classes) * config.num_keypoints
        self.caf_fields = len(config.skeleton)
        cells = self.shuffle**2
        self.cif_head = nn.Conv2d(width, cells * self.cif_fields * CIF_CHANNELS, 1)
        self.caf_head = nn.Conv2d(width, cells * self.caf_fields * CAF_CHANNELS, 1)
        self.upsample = nn.PixelShuffle(self.shuffle) if self.shuffle > 1 else nn.Identity()

    def trunk(self, images: torch.Tensor) -> torch.Tensor:
        """(n, 3, H, W) images → the backbone's features at stride 16 (ShuffleNetV2) or 4 (HRNet)."""
        features = self.backbone(self.normalize(images))
        if isinstance(features, dict):
            s16 = features["s16"]
            s32 = F.interpolate(features["s32"], size=s16.shape[-2:], mode="bilinear", align_corners=False)
            return torch.cat([s16, s32], dim=1)
        return concat_branches(features)

    def forward(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        x = self.neck(self.trunk(images))
        cif = self.upsample(self.cif_head(x))
        caf = self.upsample(self.caf_head(x))
        n, _, h, w = cif.shape
        return {
            "cif": cif.reshape(n, self.cif_fields, CIF_CHANNELS, h, w),
            "caf": caf.reshape(n, self.caf_fields, CAF_CHANNELS, h, w),
        }


# The top-down heatmap h (≈ 1 on a keypoint, ≈ 0 elsewhere) becomes the CIF confidence logit
# GAIN · h − OFFSET: sigmoid 0.02 on the background, 0.5 at h = 0.5, 0.98 at h = 1.
TOPDOWN_CONFIDENCE_GAIN = 8.0
TOPDOWN_CONFIDENCE_OFFSET = 4.0


def start_from_topdown(model: PifPaf, state_dict: dict[str, torch.Tensor]) -> list[str]:
    """Copy a trained top-down :class:`~patriot.models.hrnet.HRNetKeypoints` (its ``state_dict``)
    into an HRNet-backbone ``model``: the backbone as is, the head's 1×1 conv + BN into the
    ``neck``, and its class-agnostic heatmap conv, as the logit ``GAIN · h − OFFSET``, into every
    class's CIF confidences (every sub-pixel position of the shuffle). The CIF regressions,
    spreads and scales and the whole CAF keep their fresh initialisation. At step 0 the CIF
    confidence is the top-down heatmap of the whole frame through that sigmoid; training then has
    to adapt the scale (whole-frame aircraft are about half the top-down crops' size) and learn
    the vectors and the association. Returns the names written; a mismatch raises ValueError."""
    if not model.config.backbone.startswith("hrnet"):
        raise ValueError(
            f"pifpaf backbone {model.config.backbone!r}: a top-down hrnet starts HRNet ones only"
        )
    own = model.state_dict()
    copied = copy_topdown_trunk(own, state_dict, "neck.")
    weight, bias = topdown_heatmap_conv(state_dict, model.config.num_keypoints)
    cells = model.shuffle**2
    # the head's output channel (field f, channel c, sub-pixel p) is (f · CIF_CHANNELS + c) · cells + p
    fields = torch.arange(model.cif_fields)
    rows = ((fields * CIF_CHANNELS)[:, None] * cells + torch.arange(cells)).reshape(-1)
    keypoint = (fields % model.config.num_keypoints).repeat_interleave(cells)
    gain, offset = TOPDOWN_CONFIDENCE_GAIN, TOPDOWN_CONFIDENCE_OFFSET
    with torch.no_grad():
        own["cif_head.weight"][rows] = (gain * weight[keypoint]).to(own["cif_head.weight"].dtype)
        own["cif_head.bias"][rows] = (gain * bias[keypoint] - offset).to(own["cif_head.bias"].dtype)
    copied += ["cif_head.weight", "cif_head.bias"]
    return copied


def _laplace(distance: torch.Tensor, log_b: torch.Tensor) -> torch.Tensor:
    """The Laplace negative log-likelihood d/b + log b (b ≥ e⁻³, up to a constant)."""
    log_b = log_b.clamp(min=-3.0, max=5.0)
    return distance * torch.exp(-log_b) + log_b


def balanced_bce(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Binary cross-entropy averaged over the positive and the negative cells separately, then
    summed: a frame is > 99 % background cells, and a plain mean teaches the fields to stay off."""
    per_cell = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
    return balanced_mean(per_cell, target > 0.5)


def focal_bce(
    logits: torch.Tensor, target: torch.Tensor, alpha: float = 0.25, gamma: float = 2.0
) -> torch.Tensor:
    """Focal binary cross-entropy (Lin et al., RetinaNet, 2017; torchvision's
    :func:`~torchvision.ops.sigmoid_focal_loss`), summed over every cell and divided by the
    positive cells: the easy background fades by (1 − p_t)^γ, so the hard negatives — other
    keypoint types and classes on the same aircraft, which the balanced mean weighs at a few
    thousandths of a missed keypoint — carry the negative loss."""
    loss = torchvision.ops.sigmoid_focal_loss(logits, target, alpha=alpha, gamma=gamma, reduction="sum")
    return loss / (target > 0.5).sum().clamp(min=1)


CONFIDENCE_LOSSES = {"balanced": balanced_bce, "focal": focal_bce}


def pifpaf_loss(
    outputs: dict[str, torch.Tensor],
    cif_target: torch.Tensor,
    caf_target: torch.Tensor,
    weights=(1.0, 1.0, 0.2),
    confidence_loss: ConfidenceLoss = "balanced",
) -> tuple[torch.Tensor, dict[str, float]]:
    """Targets as :meth:`patriot.data.fields.FieldCodec.encode` writes them, batched: cif_target
        (n, C·k, 4, H, W), caf_target (n, e, 7, H, W). Confidence: ``confidence_loss`` on every
    cell (``"balanced"``: BCE with positives and background averaged apart; ``"focal"``:
    :func:`focal_bce`);
        regression: Laplace loss with the predicted spread where the target confidence is 1; scale:
        L1 on the log scale there."""
    if confidence_loss not in CONFIDENCE_LOSSES:
        raise ValueError(
            f"confidence_loss must be one of {sorted(CONFIDENCE_LOSSES)}, got {confidence_loss!r}"
        )
    bce = CONFIDENCE_LOSSES[confidence_loss]
    cif, caf = outputs["cif"], outputs["caf"]
    conf = bce(cif[:, :, 0], cif_target[:, :, 0]) + bce(caf[:, :, 0], caf_target[:, :, 0])
    cif_on, caf_on = cif_target[:, :, 0] > 0.5, caf_target[:, :, 0] > 0.5
    regression = cif.new_zeros(())
    scale = cif.new_zeros(())
    if cif_on.any():
        distance = torch.linalg.vector_norm(
            (cif[:, :, 1:3] - cif_target[:, :, 1:3]).permute(0, 1, 3, 4, 2), dim=-1
        )
        regression = regression + _laplace(distance, cif[:, :, 3])[cif_on].mean()
        scale = scale + (cif[:, :, 4] - cif_target[:, :, 3].clamp(min=1e-3).log()).abs()[cif_on].mean()
    if caf_on.any():
        for end in range(2):
            pred = caf[:, :, 1 + 2 * end : 3 + 2 * end]
            true = caf_target[:, :, 1 + 2 * end : 3 + 2 * end]
            distance = torch.linalg.vector_norm((pred - true).permute(0, 1, 3, 4, 2), dim=-1)
            regression = regression + 0.5 * _laplace(distance, caf[:, :, 5 + end])[caf_on].mean()
            log_true = caf_target[:, :, 5 + end].clamp(min=1e-3).log()
            scale = scale + 0.5 * (caf[:, :, 7 + end] - log_true).abs()[caf_on].mean()
    total = weights[0] * conf + weights[1] * regression + weights[2] * scale
    return total, {"confidence": conf.item(), "regression": regression.item(), "scale": scale.item()}


def network_fields(
    outputs: dict[str, torch.Tensor], index: int, class_index: int, num_keypoints: int
) -> Fields:
    """Image ``index`` of a forward pass → decoded :class:`~patriot.data.fields.Fields` of class
    ``class_index`` (sigmoid confidences, exp spreads and scales), numpy."""
    first = class_index * num_keypoints
    cif = outputs["cif"][index, first : first + num_keypoints].detach().float().cpu()
    caf = outputs["caf"][index].detach().float().cpu()
    e, _, h, w = caf.shape
    return Fields(
        cif_confidence=torch.sigmoid(cif[:, 0]).numpy(),
        cif_vector=cif[:, 1:3].numpy(),
        cif_spread=torch.exp(cif[:, 3].clamp(-3.0, 5.0)).numpy(),
        cif_scale=torch.exp(cif[:, 4].clamp(-5.0, 8.0)).numpy(),
        caf_confidence=torch.sigmoid(caf[:, 0]).numpy(),
        caf_vector=caf[:, 1:5].reshape(e, 2, 2, h, w).numpy(),
        caf_spread=torch.exp(caf[:, 5:7].clamp(-3.0, 5.0)).numpy(),
        caf_scale=torch.exp(caf[:, 7:9].clamp(-5.0, 8.0)).numpy(),
    )


@dataclass
class Instances:
    """Decoded aircraft of one image: classes (n,) class names, keypoints (n, k, 2) in input
    pixels (NaN where missing), confidence (n, k) in [0, 1] (0 = missing), scores (n,)."""

    classes: list[str]
    keypoints: np.ndarray
    confidence: np.ndarray
    scores: np.ndarray


def decode_pifpaf(
    outputs: dict[str, torch.Tensor],
    index: int,
    config: PifPafConfig,
    options: DecodeOptions | None = None,
    selection: SelectionOptions | FromCheckpoint | None = FROM_CHECKPOINT,
) -> Instances:
    """Image ``index`` of a forward pass → its instances, every class decoded with the shared CAF,
    then selected over all classes together (:func:`patriot.models.instance_selection.select_instances`:
    instance score, minimum keypoints, keypoint-box NMS, a cap; ``FROM_CHECKPOINT``: the options of
    ``config.selection``; ``selection=None``: the decoder's raw instances with its mean-confidence
    scores)."""
    chosen = chosen_selection(config, selection)
    codec = FieldCodec(config.input_size, config.stride, config.skeleton, config.sigmas, config.radius)
    classes, keypoints, confidence, scores = [], [], [], []
    for class_index, name in enumerate(config.classes):
        fields = network_fields(outputs, index, class_index, config.num_keypoints)
        xy, conf, score = decode_to_pixels(fields, codec, options or DecodeOptions())
        classes += [name] * len(xy)
        keypoints.append(xy)
        confidence.append(conf)
        scores.append(score)
    instances = Instances(
        classes, np.concatenate(keypoints), np.concatenate(confidence), np.concatenate(scores)
    )
    return instances if chosen is None else select_instances(instances, chosen)
