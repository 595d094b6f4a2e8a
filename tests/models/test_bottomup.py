"""The bottom-up networks: output shapes at their strides, a few training steps lower the loss on a
fixed batch (targets from projected F/A-18 keypoints), checkpoints round-trip, decoding runs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from patriot.data.codecs import HeatmapCodec
from patriot.models.checkpoint import Checkpoint, fast_layout, load_model, save_checkpoint
from patriot.models.higherhrnet import HigherHRNet, decode_higherhrnet, higherhrnet_loss
from patriot.models.pifpaf import PifPaf, decode_pifpaf, pifpaf_loss
from tests.data.aircraft_scene import overlapping_aircraft
from tests.models.bottomup_tiny import (
    TINY_HIGHERHRNET,
    TINY_PIFPAF,
    TINY_PIFPAF_HRNET,
    TINY_SIZE,
    higherhrnet_targets,
    pifpaf_targets,
    tiny_scene,
)
from tests.models.test_networks import steps

torch.set_num_threads(1)


def images(n: int = 2) -> torch.Tensor:
    generator = torch.Generator().manual_seed(1)
    return torch.rand(n, 3, TINY_SIZE[1], TINY_SIZE[0], generator=generator)


@pytest.mark.parametrize(
    "config, confidence_loss",
    [
        (TINY_PIFPAF, "balanced"),
        (TINY_PIFPAF, "focal"),
        (TINY_PIFPAF_HRNET, "balanced"),  # on an HRNet: fields at stride 4
    ],
    ids=["shufflenet-balanced", "shufflenet-focal", "hrnet-balanced"],
)
def test_pifpaf_shapes_and_training_lowers_the_loss(config, confidence_loss):
    torch.manual_seed(0)
    model = PifPaf(config)
    batch = images()
    outputs = model(batch)
    k, e, s = config.num_keypoints, len(config.skeleton), config.stride
    assert outputs["cif"].shape == (2, k, 5, TINY_SIZE[1] // s, TINY_SIZE[0] // s)
    assert outputs["caf"].shape == (2, e, 9, TINY_SIZE[1] // s, TINY_SIZE[0] // s)
    cif, caf = pifpaf_targets(config, *tiny_scene())
    cif_t, caf_t = (torch.from_numpy(np.stack([t, t])) for t in (cif, caf))
    losses = steps(
        model, lambda m: pifpaf_loss(m(batch), cif_t, caf_t, confidence_loss=confidence_loss)[0], 4, 3e-3
    )
    assert losses[-1] < 0.9 * losses[0]


def _hard_negative_gradient(loss, easy_cells: int) -> float:
    """The gradient on one confident wrong cell (logit 3, target 0) beside 10 found positives and
    ``easy_cells`` easy background cells (logit −6)."""
    logits = torch.cat([torch.full((10,), 3.0), torch.tensor([3.0]), torch.full((easy_cells,), -6.0)])
    target = torch.cat([torch.ones(10), torch.zeros(1 + easy_cells)])
    logits.requires_grad_(True)
    loss(logits, target).backward()
    return float(logits.grad[10])


def test_focal_confidence_loss_keeps_hard_negatives_weighed_as_the_background_grows():
    """The balanced mean divides a wrong cell on an aircraft by every background cell; the focal
    loss (against a hand-written RetinaNet formula) divides it by the positives only."""
    from patriot.models.pifpaf import balanced_bce, focal_bce

    logits = torch.tensor([2.0, -1.0, 0.5, -4.0])
    target = torch.tensor([1.0, 0.0, 1.0, 0.0])
    p = torch.sigmoid(logits)
    p_t = torch.where(target > 0.5, p, 1 - p)
    alpha_t = torch.where(target > 0.5, 0.25, 0.75)
    expected = (-alpha_t * (1 - p_t) ** 2 * torch.log(p_t)).sum() / 2
    # four elementwise float32 terms through two formulas (torchvision's BCE-with-logits, the
    # log of p_t here): a few ulps each, ≪ assert_close's float32 atol 1e-5 (6e-4 of this loss)
    torch.testing.assert_close(focal_bce(logits, target), expected)

    balanced = [_hard_negative_gradient(balanced_bce, n) for n in (1_000, 100_000)]
    focal = [_hard_negative_gradient(focal_bce, n) for n in (1_000, 100_000)]
    assert balanced[1] < 0.02 * balanced[0]
    assert focal[1] == pytest.approx(focal[0], rel=1e-3)
    assert focal[1] > 100 * balanced[1]


@pytest.mark.parametrize("heatmap_loss", ["mse", "balanced"])
def test_higherhrnet_shapes_and_training_lowers_the_loss(heatmap_loss):
    torch.manual_seed(0)
    model = HigherHRNet(TINY_HIGHERHRNET)
    batch = images()
    outputs = model(batch)
    width, height = TINY_SIZE
    assert outputs["heatmaps_low"].shape == (2, 17, height // 4, width // 4)
    assert outputs["tags"].shape == (2, 17, height // 4, width // 4)
    assert outputs["heatmaps_high"].shape == (2, 17, height // 2, width // 2)
    targets = higherhrnet_targets(TINY_HIGHERHRNET, *tiny_scene())
    stacked = {key: torch.from_numpy(np.stack([v, v])) for key, v in targets.items()}
    losses = steps(
        model,
        lambda m: higherhrnet_loss(m(batch), stacked, tag_weight=1.0, heatmap_loss=heatmap_loss)[0],
        4,
        3e-3,
    )
    assert losses[-1] < 0.9 * losses[0]


def test_balanced_heatmap_loss_keeps_missed_keypoints_costly_as_the_frame_grows():
    """An all-zero prediction: the plain mean falls with every background cell added, the balanced
    loss stays the Gaussians' mean square (computed by hand)."""
    from patriot.models.higherhrnet import balanced_mse

    gaussian = torch.tensor([1.0, 0.6, 0.6, 0.2, 0.005])  # the last one is outside the support
    for background in (100, 100_000):
        target = torch.cat([gaussian, torch.zeros(background)])
        zero = torch.zeros_like(target)
        expected = (gaussian[:4] ** 2).mean() + gaussian[4] ** 2 / (background + 1)
        # float32 means of ≤ 1e5 terms, all but five exactly zero: a few ulps, within the default
        torch.testing.assert_close(balanced_mse(zero, target), expected)
        assert torch.nn.functional.mse_loss(zero, target) < 2.0 / background
    with pytest.raises(ValueError, match="heatmap_loss"):
        higherhrnet_loss({}, {}, heatmap_loss="focal")


def test_checkpoints_round_trip_and_decode(tmp_path):
    batch = images(1)
    for name, network, config, decode in (
        ("pifpaf", PifPaf, TINY_PIFPAF, decode_pifpaf),
        ("higherhrnet", HigherHRNet, TINY_HIGHERHRNET, decode_higherhrnet),
    ):
        torch.manual_seed(0)
        model = fast_layout(network(config)).eval()  # the layout load_model gives
        save_checkpoint(tmp_path / f"{name}.pt", Checkpoint(name, config.to_json(), model.state_dict()))
        loaded, saved = load_model(tmp_path / f"{name}.pt", name)
        assert saved.model_config() == config
        with torch.no_grad():
            expected, got = model(batch), loaded(batch)
        for key in expected:  # the same weights in the same layout run the same kernels
            torch.testing.assert_close(got[key], expected[key], rtol=0, atol=0)
        instances = decode(got, 0, config)
        n = len(instances.classes)
        assert instances.keypoints.shape == (n, 17, 2) and instances.confidence.shape == (n, 17)
        assert set(instances.classes) <= set(config.classes)


def test_higherhrnet_keeps_one_instance_per_aircraft_when_every_class_finds_it():
    """Started from the class-agnostic top-down head every class's heatmaps find each aircraft:
    the selection (NMS over the classes) keeps one instance of each, the raw decoding all."""
    size = (640, 384)  # decoding only: the scene at a third of its 1920-px size
    keypoints, visible = overlapping_aircraft(scale=size[0] / 1920)
    one_class = dataclasses.replace(TINY_HIGHERHRNET, input_size=size)
    config = dataclasses.replace(one_class, classes=("fa18", "e2"))
    targets = higherhrnet_targets(one_class, keypoints, visible)
    low, high = (torch.from_numpy(targets[key]) for key in ("heatmaps_low", "heatmaps_high"))
    codec = HeatmapCodec(size, 4, one_class.sigma)
    ys, xs = np.mgrid[0 : low.shape[1], 0 : low.shape[2]]
    cells = np.stack([xs, ys], -1).astype(float)
    tags = np.zeros(low.shape, np.float32)  # each cell: 3 × the index of the nearest aircraft's keypoint
    for j in range(17):
        centres = codec.to_heatmap(keypoints[:, j])
        tags[j] = 3.0 * np.linalg.norm(cells[None] - centres[:, None, None], axis=-1).argmin(axis=0)
    outputs = {
        "heatmaps_low": torch.cat([low, low])[None],
        "heatmaps_high": torch.cat([high, high])[None],
        "tags": torch.from_numpy(tags)[None],
    }
    raw = decode_higherhrnet(outputs, 0, config, selection=None)
    kept = decode_higherhrnet(outputs, 0, config)
    assert len(raw.classes) == 2 * len(keypoints) and set(raw.classes) == {"fa18", "e2"}
    assert len(kept.classes) == len(keypoints)
    for truth, found in zip(keypoints, visible, strict=True):  # every aircraft kept, in place
        error = [np.nanmax(np.linalg.norm(xy[found] - truth[found], axis=1)) for xy in kept.keypoints]
        assert min(error) < 1.0
