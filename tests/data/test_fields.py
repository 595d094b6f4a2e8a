"""CIF/CAF composite fields: encode the projected keypoints of overlapping F/A-18s → decode → the
same keypoints, grouped into the same aircraft."""

from __future__ import annotations

import numpy as np
import pytest

from patriot.data.fields import FieldCodec
from patriot.data.fields_decoder import DecodeOptions, accumulate_cif, decode_to_pixels
from tests.data.aircraft_scene import IMAGE_SIZE, boxes_overlap, overlapping_aircraft


@pytest.fixture(scope="module")
def scene():
    return overlapping_aircraft()


@pytest.fixture(scope="module", params=[8, 4], ids=["stride8", "stride4"])
def codec(fa18, request):
    """The ShuffleNetV2 fields' stride (8) and the HRNet ones' (4)."""
    return FieldCodec(IMAGE_SIZE, request.param, tuple(fa18.skeleton), tuple(fa18.sigmas))


def match(decoded: np.ndarray, confidence: np.ndarray, truth: np.ndarray, visible: np.ndarray) -> list[int]:
    """For each decoded instance the true aircraft with the smallest median keypoint distance."""
    out = []
    for xy, conf in zip(decoded, confidence, strict=True):
        found = conf > 0
        distance = np.linalg.norm(truth[:, found] - xy[None, found], axis=-1)
        distance = np.where(visible[:, found], distance, np.inf)
        out.append(int(np.argmin(np.median(distance, axis=1))))
    return out


def test_scene_has_overlapping_aircraft(scene):
    keypoints, visible = scene
    assert boxes_overlap(keypoints) and visible.all(axis=1).sum() >= 2


def test_cif_vectors_point_to_the_nearest_instance_keypoint(scene, codec):
    keypoints, visible = scene
    cif, _ = codec.encode(keypoints, visible)
    kind, ys, xs = np.nonzero(cif[:, 0] > 0)
    cells = np.stack([xs, ys], 1).astype(float)
    pointed = codec.grid.from_heatmap(cells + cif[kind, 1:3, ys, xs])
    # independently: distances from each cell to every aircraft's keypoint of that kind
    centres = codec.grid.to_heatmap(keypoints[:, kind])  # (n, m, 2)
    nearest = np.linalg.norm(centres - cells[None], axis=-1).argmin(axis=0)
    # the targets are float32: a point comes back with float32 roundings of its coordinate, ≤ 6e-8
    # of it; rtol's default 1e-7 of the coordinate plus 1e-6 px holds that (elementwise, any CPU)
    np.testing.assert_allclose(pointed, keypoints[nearest, kind], atol=1e-6)
    assert np.linalg.norm(codec.grid.to_heatmap(pointed) - cells, axis=1).max() <= codec.radius + 1e-9


def test_caf_vectors_point_to_both_ends_of_one_aircraft_edge(scene, codec):
    keypoints, visible = scene
    _, caf = codec.encode(keypoints, visible)
    for edge, (a, b) in enumerate(codec.skeleton):
        ys, xs = np.nonzero(caf[edge, 0] > 0)
        cells = np.stack([xs, ys], 1).astype(float)
        start = codec.grid.from_heatmap(cells + caf[edge, 1:3, ys, xs])
        end = codec.grid.from_heatmap(cells + caf[edge, 3:5, ys, xs])
        owner = np.linalg.norm(keypoints[:, a][:, None] - start[None], axis=-1).argmin(axis=0)
        # float32 targets, as for the CIF
        np.testing.assert_allclose(start, keypoints[owner, a], atol=1e-6)
        np.testing.assert_allclose(end, keypoints[owner, b], atol=1e-6)


def test_accumulated_confidence_peaks_at_the_keypoints(scene, codec):
    keypoints, visible = scene
    fields = codec.target_fields(*codec.encode(keypoints, visible))
    options = DecodeOptions(hr_factor=2)
    hr = accumulate_cif(fields, options)
    hr_cells = (codec.grid.to_heatmap(keypoints) + 0.5) * options.hr_factor - 0.5  # (n, k, 2)
    for i in range(len(keypoints)):
        for j in np.nonzero(visible[i])[0]:
            col, row = np.round(hr_cells[i, j]).astype(int)
            window = hr[j, row - 3 : row + 4, col - 3 : col + 4]
            assert hr[j, row, col] >= 0.8 * window.max() and window.max() > 0.5


def test_round_trip_recovers_every_keypoint_within_a_pixel_and_keeps_aircraft_apart(scene, codec):
    keypoints, visible = scene
    fields = codec.target_fields(*codec.encode(keypoints, visible))
    decoded, confidence, scores = decode_to_pixels(fields, codec)
    assert len(decoded) == len(keypoints)
    owners = match(decoded, confidence, keypoints, visible)
    assert sorted(owners) == list(range(len(keypoints)))  # one decoded instance per aircraft
    for xy, conf, owner in zip(decoded, confidence, owners, strict=True):
        assert ((conf > 0) == visible[owner]).all()
        error = np.linalg.norm(xy[visible[owner]] - keypoints[owner, visible[owner]], axis=1)
        assert error.max() < 1.0
    assert (scores > 0.5).all() and (np.diff(scores) <= 1e-12).all()


def test_a_hidden_keypoint_is_not_decoded(scene, codec):
    keypoints, visible = scene
    hidden = visible.copy()
    hidden[0, 4] = False  # AC 0's left wingtip, a leaf of the skeleton
    fields = codec.target_fields(*codec.encode(keypoints, hidden))
    decoded, confidence, _ = decode_to_pixels(fields, codec)
    owners = match(decoded, confidence, keypoints, hidden)
    first = owners.index(0)
    assert confidence[first, 4] == 0 and np.isnan(decoded[first, 4]).all()
    assert (confidence[first, hidden[0]] > 0).all()
