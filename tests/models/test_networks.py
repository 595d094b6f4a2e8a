"""The three networks: output shapes, a few training steps lower the loss on a fixed batch, and
the full-size checkpoints fit in 25 MB."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from patriot.assets import aircraft_classes
from patriot.data.codecs import HeatmapCodec, YawBinCodec
from patriot.models.detector import DetectorConfig, build_detector, detect
from patriot.models.encdec import EncDecConfig, EncoderDecoder, encdec_loss
from patriot.models.hrnet import HRNetConfig, HRNetKeypoints, heatmap_loss
from tests.models.tiny import TINY_DETECTOR, TINY_ENCDEC, TINY_HRNET, biased_detector


def steps(model, loss_of, n: int, lr: float) -> list[float]:
    """Loss before each of ``n`` Adam steps on the same batch, and after the last."""
    torch.manual_seed(0)
    optimizer = torch.optim.Adam(model.parameters(), lr=lr)
    model.train()
    losses = []
    for _ in range(n):
        loss = loss_of(model)
        losses.append(loss.item())
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    losses.append(loss_of(model).item())
    return losses


def test_hrnet_heatmaps_at_stride_4_and_a_train_step_lowers_the_loss(rng):
    torch.manual_seed(0)
    model = HRNetKeypoints(TINY_HRNET)
    codec = HeatmapCodec(TINY_HRNET.input_size, 4, TINY_HRNET.sigma)
    images = torch.rand(2, 3, 64, 64)
    keypoints = rng.uniform(8, 56, (2, 17, 2))
    targets = [codec.encode(k, np.ones(17, bool)) for k in keypoints]
    heatmaps = torch.from_numpy(np.stack([t[0] for t in targets]))
    weights = torch.from_numpy(np.stack([t[1] for t in targets]))
    assert model(images).shape == (2, 17, 16, 16)
    losses = steps(model, lambda m: heatmap_loss(m(images), heatmaps, weights), 4, 1e-3)
    assert losses[-1] < 0.7 * losses[0]


def test_encdec_outputs_and_its_losses_fall():
    torch.manual_seed(0)
    model = EncoderDecoder(TINY_ENCDEC)
    codec = YawBinCodec(TINY_ENCDEC.num_bins, TINY_ENCDEC.overlap)
    images = torch.rand(4, 3, 64, 64)
    label, covered, offset = (
        torch.from_numpy(a) for a in codec.encode(np.array([-170.0, -20.0, 45.0, 179.0]))
    )
    targets = {"label": label, "covered": covered, "offset": offset, "reference": torch.rand(4, 2) - 0.5}
    outputs = model(images)
    assert outputs["reconstruction"].shape == images.shape
    assert outputs["bin_logits"].shape == outputs["bin_offsets"].shape == (4, TINY_ENCDEC.num_bins)
    assert outputs["bin_offsets"].abs().max() <= 1 and outputs["reference"].shape == (4, 2)

    def loss_of(m):
        return encdec_loss(m(images), images, targets, TINY_ENCDEC.loss_weights)[0]

    losses = steps(model, loss_of, 5, 3e-3)
    assert losses[-1] < 0.8 * losses[0]


def test_detector_train_step_lowers_the_loss_and_detect_maps_boxes_to_the_image():
    torch.manual_seed(0)
    model = build_detector(TINY_DETECTOR)
    images = [torch.rand(3, 128, 224)]
    targets = [{"boxes": torch.tensor([[40.0, 30.0, 120.0, 90.0]]), "labels": torch.tensor([1])}]

    def loss_of(m):
        m.train()
        return sum(m(images, targets).values())

    losses = steps(model, loss_of, 3, 1e-3)
    assert losses[-1] < losses[0]
    found = detect(
        biased_detector(), TINY_DETECTOR, {"cam": np.zeros((256, 448, 3), np.uint8)}, score_threshold=0.5
    )
    boxes = found["cam"].boxes
    assert len(boxes) > 0 and set(found["cam"].class_names) <= {"fa18"}
    assert boxes.min() >= 0 and boxes[:, 2].max() <= 448 and boxes[:, 3].max() <= 256
    assert boxes[:, 2].max() > 224  # scaled back from the 224 px network input


@pytest.mark.parametrize(
    "build",
    [
        lambda: build_detector(DetectorConfig((*aircraft_classes(), "person", "tractor"))),
        lambda: HRNetKeypoints(HRNetConfig()),
        lambda: EncoderDecoder(EncDecConfig()),
    ],
)
def test_full_size_weights_fit_25_mb_in_float16(build):
    model = build()
    megabytes = (
        sum(
            t.numel() * (2 if t.is_floating_point() else t.element_size())
            for t in model.state_dict().values()
        )
        / 1e6
    )
    assert megabytes < 25
