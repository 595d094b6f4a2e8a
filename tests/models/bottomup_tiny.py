"""Tiny bottom-up configurations, a fixed training batch built from projected F/A-18 keypoints and
untrained checkpoints for the pipeline tests (fast on 2 CPU cores)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from patriot.data.codecs import HeatmapCodec
from patriot.data.fields import FieldCodec
from patriot.data.tags import multi_instance_heatmaps, tag_indices
from patriot.models.checkpoint import Checkpoint, save_checkpoint
from patriot.models.higherhrnet import HigherHRNet, HigherHRNetConfig
from patriot.models.pifpaf import PifPaf, PifPafConfig
from tests.data.aircraft_scene import overlapping_aircraft

TINY_SIZE = (160, 96)
TINY_PIFPAF = PifPafConfig(input_size=TINY_SIZE, backbone="shufflenet_v2_x0_5", head_channels=32)
# pifpaf on an HRNet (the trunk a top-down hrnet starts), fields at stride 4
TINY_PIFPAF_HRNET = PifPafConfig(
    input_size=TINY_SIZE, backbone="hrnet_w18_small", head_channels=None, stride=4
)
TINY_HIGHERHRNET = HigherHRNetConfig(
    input_size=TINY_SIZE, backbone="hrnet_w18_small", deconv_channels=16, deconv_blocks=1, max_instances=4
)


def tiny_scene() -> tuple[np.ndarray, np.ndarray]:
    """The overlapping aircraft of the codec tests in a 160×96 frame ((n, 17, 2) px, (n, 17))."""
    return overlapping_aircraft(scale=TINY_SIZE[0] / 1920)


def pifpaf_targets(config: PifPafConfig, keypoints: np.ndarray, visible: np.ndarray):
    codec = FieldCodec(config.input_size, config.stride, config.skeleton, config.sigmas, config.radius)
    return codec.encode(keypoints, visible)


def higherhrnet_targets(config: HigherHRNetConfig, keypoints: np.ndarray, visible: np.ndarray) -> dict:
    low, high = (HeatmapCodec(config.input_size, s, config.sigma) for s in config.strides)
    index, valid = tag_indices(low, keypoints, visible, config.max_instances)
    return {
        "heatmaps_low": multi_instance_heatmaps(low, keypoints, visible),
        "heatmaps_high": multi_instance_heatmaps(high, keypoints, visible),
        "tag_index": index,
        "tag_valid": valid,
    }


def write_tiny_bottomup_weights(directory: Path, pifpaf_config: PifPafConfig = TINY_PIFPAF) -> Path:
    """higherhrnet.pt and pifpaf.pt (untrained, tiny; pifpaf's of ``pifpaf_config``) in
    ``directory``, like shipped ones. The output biases are raised so the untrained networks hand
    keypoints to the solver."""
    directory.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(0)
    pifpaf = PifPaf(pifpaf_config)
    higher = HigherHRNet(TINY_HIGHERHRNET)
    with torch.no_grad():
        higher.high_head.bias.fill_(0.5)
    for name, model, config in (("pifpaf", pifpaf, pifpaf_config), ("higherhrnet", higher, TINY_HIGHERHRNET)):
        checkpoint = Checkpoint(name, config.to_json(), model.state_dict(), classes=list(config.classes))
        save_checkpoint(directory / f"{name}.pt", checkpoint, half=True)
    return directory
