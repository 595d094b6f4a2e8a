"""A HigherHRNet started from a trained top-down HRNet (``--init-backbone``) is, at step 0, the
top-down network applied to the whole frame: its stride-4 heatmaps of every class equal the
top-down network's output on the same image."""

from __future__ import annotations

import pytest
import torch

from patriot.models.higherhrnet import HigherHRNet, HigherHRNetConfig, start_from_topdown
from patriot.models.hrnet import HRNetConfig, HRNetKeypoints


def trained_looking(model: torch.nn.Module, seed: int) -> torch.nn.Module:
    """``model`` with random batch-norm statistics, so that copying them is tested too."""
    generator = torch.Generator().manual_seed(seed)
    for module in model.modules():
        if isinstance(module, torch.nn.BatchNorm2d):
            module.running_mean.copy_(torch.randn(module.running_mean.shape, generator=generator) * 0.1)
            module.running_var.copy_(torch.rand(module.running_var.shape, generator=generator) + 0.5)
    return model.eval()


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
    for class_index in range(2):
        torch.testing.assert_close(heatmaps[:, 17 * class_index : 17 * (class_index + 1)], expected)
    torch.testing.assert_close(bottomup.low_head.weight[34:], fresh_tags)


def test_another_keypoint_count_or_backbone_is_refused():
    topdown = HRNetKeypoints(HRNetConfig(num_keypoints=5, input_size=(64, 64)))
    bottomup = HigherHRNet(HigherHRNetConfig(input_size=(128, 96), deconv_channels=16, deconv_blocks=1))
    with pytest.raises(ValueError, match="5 keypoints"):
        start_from_topdown(bottomup, topdown.state_dict())
    other = HRNetKeypoints(HRNetConfig(backbone="hrnet_w18_small", input_size=(64, 64)))
    with pytest.raises(ValueError):
        start_from_topdown(bottomup, other.state_dict())
