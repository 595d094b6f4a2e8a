"""Heatmap and yaw-bin codecs: encode the truth, decode it back."""

from __future__ import annotations

import numpy as np
import pytest

from patriot.data.codecs import HeatmapCodec, YawBinCodec
from patriot.records import wrap_deg


@pytest.fixture
def codec():
    return HeatmapCodec(input_size=(256, 192), stride=4, sigma=2.0)


def test_dark_decoder_recovers_sub_pixel_keypoints_and_argmax_does_not(codec, rng):
    keypoints = np.column_stack([rng.uniform(4, 251, 300), rng.uniform(4, 187, 300)])
    heatmaps, weights = codec.encode(keypoints, np.ones(300, bool))
    assert weights.all()
    errors = {}
    for refine in ("dark", "quadratic", "argmax"):
        decoded, confidence = codec.decode(heatmaps, refine)
        errors[refine] = np.linalg.norm(decoded - keypoints, axis=1)
        assert confidence.min() > 0.9  # the peak of a sampled unit Gaussian
    assert errors["dark"].max() < 0.05
    # the integer peak is off by up to half a cell (2 px at stride 4); quadratic is in between
    assert errors["argmax"].mean() > 0.8 and errors["argmax"].max() > 1.5
    assert errors["dark"].mean() < errors["quadratic"].mean() < errors["argmax"].mean()


def test_heatmap_peak_and_coordinate_convention(codec):
    # crop pixel u ↔ heatmap cell (u + 0.5)/4 − 0.5: pixel 5.5 is the centre of cell 1
    heatmaps, _ = codec.encode(np.array([[5.5, 9.5]]), np.array([True]))
    assert np.unravel_index(heatmaps[0].argmax(), heatmaps[0].shape) == (2, 1)
    assert heatmaps[0, 2, 1] == pytest.approx(1.0)
    np.testing.assert_allclose(codec.from_heatmap(codec.to_heatmap([[3.2, 7.9]])), [[3.2, 7.9]])


def test_batched_decode_shapes_and_weights(codec):
    keypoints = np.array([[30.0, 40.0], [100.0, 20.0], [-80.0, 50.0], [60.0, 60.0]])
    heatmaps, weights = codec.encode(keypoints, np.array([True, True, True, False]))
    np.testing.assert_array_equal(weights, [1, 1, 0, 0])  # far outside, not visible
    assert not heatmaps[2:].any()
    batch = np.stack([heatmaps, heatmaps[::-1]])
    decoded, confidence = codec.decode(batch)
    assert decoded.shape == (2, 4, 2) and confidence.shape == (2, 4)
    np.testing.assert_allclose(decoded[0, :2], keypoints[:2], atol=0.05)
    np.testing.assert_allclose(decoded[1, 2], keypoints[1], atol=0.05)  # reversed order
    assert confidence[0, 2] == 0.0


def test_dark_is_exact_at_the_border(codec):
    keypoints = np.array([[0.5, 100.0], [254.7, 3.1], [128.0, 190.6]])
    heatmaps, _ = codec.encode(keypoints, np.ones(3, bool))
    decoded, _ = codec.decode(heatmaps, "dark")
    np.testing.assert_allclose(decoded, keypoints, atol=0.05)


@pytest.mark.parametrize("num_bins,overlap", [(8, 0.5), (12, 0.25), (4, 1.0)])
def test_yaw_bins_round_trip_across_180(num_bins, overlap):
    codec = YawBinCodec(num_bins, overlap)
    edges = np.arange(num_bins) * 360 / num_bins + 180 / num_bins  # bin boundaries
    yaws = np.concatenate(
        [np.linspace(-180, 180, 721), [180.0, -180.0, 179.999, -179.999, 0.0], edges, edges + 1e-6]
    )
    label, covered, offset = codec.encode(yaws)
    assert covered.sum(axis=1).min() >= 1 and covered[np.arange(len(yaws)), label].all()
    # decoding from the nearest bin, or from any other bin that covers the yaw, gives it back
    for choice in ("label", "other"):
        bins = label.copy()
        if choice == "other":
            other = covered.copy()
            other[np.arange(len(yaws)), label] = 0
            has_other = other.any(axis=1)
            bins[has_other] = other[has_other].argmax(axis=1)
        logits = np.full((len(yaws), num_bins), -5.0)
        logits[np.arange(len(yaws)), bins] = 5.0
        decoded, confidence = codec.decode(logits, offset)
        difference = np.array([wrap_deg(d) for d in decoded - yaws])
        assert np.abs(difference).max() < 1e-4
        assert np.all((decoded > -180) & (decoded <= 180))
        np.testing.assert_allclose(confidence, np.exp(5) / (np.exp(5) + (num_bins - 1) * np.exp(-5)))
