"""A bottom-up network started from a trained top-down HRNet (``--init-backbone``) is, at step 0,
the top-down network applied to the whole frame: HigherHRNet's stride-4 heatmaps of every class
equal the top-down network's output on the same image, and pifpaf's CIF confidences of every
class are that output through the documented logit, at every sub-pixel of its shuffle."""

from __future__ import annotations

import pytest
import torch
import torch.nn.functional as F

from patriot.models.higherhrnet import HigherHRNet, HigherHRNetConfig, start_from_topdown
from patriot.models.hrnet import HRNetConfig, HRNetKeypoints, concat_branches
from patriot.models.pifpaf import (
    TOPDOWN_CONFIDENCE_GAIN,
    TOPDOWN_CONFIDENCE_OFFSET,
    PifPaf,
    PifPafConfig,
)
from patriot.models.pifpaf import start_from_topdown as pifpaf_from_topdown


def trained_looking(model: torch.nn.Module, seed: int) -> torch.nn.Module:
    """``model`` with random batch-norm statistics, so that copying them is tested too."""
    generator = torch.Generator().manual_seed(seed)
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.copy_(torch.randn(module.running_mean.shape, generator=generator) * 0.1)
            module.running_var.copy_(torch.rand(module.running_var.shape, generator=generator) + 0.5)
    return model.eval()


def reordering_bound(
    topdown: HRNetKeypoints, image: torch.Tensor, gain: float = 1.0, offset: float = 0.0
) -> torch.Tensor:
    """(1, k, h, w): how far two float32 evaluations of ``gain`` × the top-down heatmap conv (the
    last 1×1, ``head.3``) − ``offset`` may lie apart when they differ only in the order they sum
    its ``c`` products and bias (conv kernels blocking 17 or hundreds of output channels) and in
    where the gain and offset are applied (folded into the weights once, or applied after).

    Each float32 sum is within (c + 1)·u·Σ|terms| of the exact one (u = eps/2: one rounding per
    product and per addition), the offset folded into the bias and the offset subtracted after
    add one rounding each (u·|value| ≤ u·Σ|terms|), and the gain is a power of two (exact): so the
    two lie within (c + 3)·eps·Σ|terms|, with Σ|terms| = gain·(|w|·|x| + |b|) + offset from the
    layer's own input, in float64. The backbone and the 1×1 + BN before the conv run the same
    shapes in both networks, hence the same kernels, and add nothing."""
    conv = topdown.head[3]
    with torch.no_grad():
        features = topdown.head[:3](concat_branches(topdown.backbone(topdown.normalize(image))))
        terms = F.conv2d(features.double().abs(), conv.weight.double().abs(), conv.bias.double().abs())
    return (conv.in_channels + 3) * torch.finfo(torch.float32).eps * (gain * terms + offset)


def assert_within(got: torch.Tensor, expected: torch.Tensor, bound: torch.Tensor) -> None:
    difference = (got.double() - expected.double()).abs()
    worst = (difference - bound).argmax()
    assert (difference <= bound).all(), (
        f"{int((difference > bound).sum())} of {difference.numel()} values differ by more than the "
        f"summation-order bound; worst {difference.flatten()[worst]:.3g} > {bound.flatten()[worst]:.3g}"
    )


def test_every_class_starts_with_the_topdown_heatmaps_and_tags_start_fresh():
    torch.manual_seed(0)
    topdown = trained_looking(HRNetKeypoints(HRNetConfig(input_size=(64, 64))), seed=1)
    config = HigherHRNetConfig(
        classes=("fa18", "e2"), input_size=(128, 96), deconv_channels=16, deconv_blocks=1
    )
    bottomup = HigherHRNet(config).eval()
    fresh_tags = bottomup.low_head.weight[34:].clone()
    copied = start_from_topdown(bottomup, topdown.state_dict())
    assert "low_head.weight" in copied and any(n.startswith("fuse.") for n in copied)
    image = torch.rand(1, 3, 96, 128)
    with torch.no_grad():
        expected = topdown(image)
        heatmaps = bottomup(image)["heatmaps_low"]
    assert heatmaps.shape == (1, 34, 24, 32)
    bound = reordering_bound(topdown, image)
    for class_index in range(2):
        assert_within(heatmaps[:, 17 * class_index : 17 * (class_index + 1)], expected, bound)
    torch.testing.assert_close(bottomup.low_head.weight[34:], fresh_tags, rtol=0, atol=0)  # untouched


def test_another_keypoint_count_or_backbone_is_refused():
    topdown = HRNetKeypoints(HRNetConfig(num_keypoints=5, input_size=(64, 64)))
    bottomup = HigherHRNet(HigherHRNetConfig(input_size=(128, 96), deconv_channels=16, deconv_blocks=1))
    with pytest.raises(ValueError, match="5 keypoints"):
        start_from_topdown(bottomup, topdown.state_dict())
    other = HRNetKeypoints(HRNetConfig(backbone="hrnet_w18_small", input_size=(64, 64)))
    with pytest.raises(ValueError):
        start_from_topdown(bottomup, other.state_dict())


@pytest.mark.parametrize("stride", [4, 2])
def test_pifpaf_cif_confidences_start_as_the_topdown_heatmaps_and_the_caf_fresh(stride):
    torch.manual_seed(0)
    topdown = trained_looking(HRNetKeypoints(HRNetConfig(input_size=(64, 64))), seed=2)
    config = PifPafConfig(
        classes=("fa18", "e2"),
        input_size=(128, 96),
        backbone="hrnet_w18_small_v2",
        head_channels=None,
        stride=stride,
    )
    bottomup = PifPaf(config).eval()
    fresh_caf = bottomup.caf_head.weight.clone()
    copied = pifpaf_from_topdown(bottomup, topdown.state_dict())
    assert "cif_head.weight" in copied and any(n.startswith("neck.") for n in copied)
    image = torch.rand(1, 3, 96, 128)
    with torch.no_grad():
        expected = TOPDOWN_CONFIDENCE_GAIN * topdown(image) - TOPDOWN_CONFIDENCE_OFFSET  # (1, 17, 24, 32)
        cif = bottomup(image)["cif"]
    assert cif.shape == (1, 34, 5, 96 // stride, 128 // stride)
    bound = reordering_bound(topdown, image, TOPDOWN_CONFIDENCE_GAIN, TOPDOWN_CONFIDENCE_OFFSET)
    repeat = 4 // stride  # stride 2: each stride-4 cell's four sub-pixels
    expected = expected.repeat_interleave(repeat, dim=2).repeat_interleave(repeat, dim=3)
    bound = bound.repeat_interleave(repeat, dim=2).repeat_interleave(repeat, dim=3)
    for class_index in range(2):
        assert_within(cif[:, 17 * class_index : 17 * (class_index + 1), 0], expected, bound)
    torch.testing.assert_close(bottomup.caf_head.weight, fresh_caf, rtol=0, atol=0)  # untouched


def test_pifpaf_refuses_a_shufflenet_start_and_another_keypoint_count():
    topdown = HRNetKeypoints(HRNetConfig(num_keypoints=5, input_size=(64, 64)))
    hrnet_pifpaf = PifPaf(
        PifPafConfig(input_size=(128, 96), backbone="hrnet_w18_small_v2", head_channels=None, stride=4)
    )
    with pytest.raises(ValueError, match="5 keypoints"):
        pifpaf_from_topdown(hrnet_pifpaf, topdown.state_dict())
    shufflenet = PifPaf(PifPafConfig(input_size=(128, 96), backbone="shufflenet_v2_x0_5", head_channels=32))
    with pytest.raises(ValueError, match="HRNet ones only"):
        pifpaf_from_topdown(shufflenet, HRNetKeypoints(HRNetConfig(input_size=(64, 64))).state_dict())


def test_pifpaf_strides_its_backbone_cannot_give_are_refused():
    with pytest.raises(ValueError, match="stride must be one of"):
        PifPaf(PifPafConfig(input_size=(128, 96), backbone="hrnet_w18_small_v2", stride=8))
