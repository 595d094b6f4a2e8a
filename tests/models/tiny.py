"""Tiny configurations and untrained checkpoints for the top-down tests (fast on 2 CPU cores)."""

from __future__ import annotations

from pathlib import Path

import torch

from patriot.data.toy import CATEGORIES, write_toy_dataset
from patriot.models.checkpoint import Checkpoint, save_checkpoint
from patriot.models.detector import DetectorConfig, build_detector
from patriot.models.encdec import EncDecConfig, EncoderDecoder
from patriot.models.hrnet import HRNetConfig, HRNetKeypoints

TINY_DETECTOR = DetectorConfig(
    tuple(CATEGORIES),
    min_size=128,
    max_size=224,
    detections_per_image=20,
    test_proposals=50,
    rois_per_image=64,
)
TINY_HRNET = HRNetConfig(input_size=(64, 64))
TINY_ENCDEC = EncDecConfig(input_size=64, channels=(16, 32, 64), code_channels=16, hidden=64)


def toy_dataset(root: Path, frames: int = 3) -> Path:
    return write_toy_dataset(root, frames=frames)


def biased_detector() -> torch.nn.Module:
    """An untrained detector whose classifier is biased to call every proposal an F/A-18, so the
    pipelines downstream get crops to work on."""
    torch.manual_seed(0)
    model = build_detector(TINY_DETECTOR)
    with torch.no_grad():
        model.roi_heads.box_predictor.cls_score.bias[1] = 6.0
    return model


def write_tiny_weights(directory: Path) -> Path:
    """detector.pt, hrnet.pt and encdec.pt (untrained, tiny) in ``directory``, like the shipped ones."""
    directory.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(0)
    hrnet = HRNetKeypoints(TINY_HRNET)
    with torch.no_grad():
        hrnet.head[-1].bias.fill_(1.0)  # peaks ≥ the pipeline's keypoint threshold
    networks = {"detector": (biased_detector(), TINY_DETECTOR), "hrnet": (hrnet, TINY_HRNET)}
    networks["encdec"] = (EncoderDecoder(TINY_ENCDEC), TINY_ENCDEC)
    for name, (model, config) in networks.items():
        checkpoint = Checkpoint(name, config.to_json(), model.state_dict(), classes=list(CATEGORIES))
        save_checkpoint(directory / f"{name}.pt", checkpoint, half=True)
    return directory
