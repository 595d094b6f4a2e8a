"""The compiled CIF/CAF decoder (numba kernels in patriot.data.fields_decoder) returns what the plain
Python decoder it replaced returns (tests/data/fields_reference.py), within 1e-9 cells: on the
targets of many overlapping aircraft and on noisy and random fields, in both field dtypes."""

from __future__ import annotations

import numpy as np
import pytest

from patriot.data import fields_decoder as compiled
from patriot.data.fields import FieldCodec, Fields
from patriot.data.fields_decoder import DecodeOptions, decode_instances
from tests.data import fields_reference as reference
from tests.data.aircraft_scene import IMAGE_SIZE, boxes_overlap, overlapping_aircraft

# 36 F/A-18s on a 6 m × 5 m grid in pano_2's view (they are 17 m long): a crowded deck
CROWD = tuple(
    (
        226.0 + 6.0 * i,
        12.0 + 5.0 * j,
        (97.0 * i + 41.0 * j) % 360 - 180,
        "folded" if (i + j) % 3 else "spread",
    )
    for i in range(6)
    for j in range(6)
)
OPTIONS = (
    DecodeOptions(),
    # other radii: a refinement window of 13 × 13 cells (numpy's pairwise sums past 128 terms),
    # a coarser map, few instances
    DecodeOptions(hr_factor=1, seed_radius=1.5, refine_radius=2.5, keypoint_threshold=0.05, max_instances=12),
)


@pytest.fixture(scope="module")
def codec(fa18):
    return FieldCodec(IMAGE_SIZE, 8, tuple(fa18.skeleton), tuple(fa18.sigmas))


@pytest.fixture(scope="module")
def crowd():
    return overlapping_aircraft(CROWD)


def assert_same_instances(fields: Fields, skeleton, options: DecodeOptions) -> int:
    """Compiled and reference decoders agree; returns the number of instances."""
    keypoints, confidence, scores = decode_instances(fields, skeleton, options)
    want_keypoints, want_confidence, want_scores = reference.reference_decode_instances(
        fields, skeleton, options
    )
    assert keypoints.shape == want_keypoints.shape
    np.testing.assert_array_equal(np.isnan(keypoints), np.isnan(want_keypoints))
    # the same float32 sums in the same order (see _splat) and float64 kernels c·exp(−d/b) on both
    # sides; NumPy's vectorised exp and numba's libm one may differ by an ulp (≈ 2e-16 relative),
    # ~1e-13 px at these coordinates and confidences ≤ 1: 1e-9 holds thousands of such ulps
    np.testing.assert_allclose(keypoints, want_keypoints, rtol=0, atol=1e-9, equal_nan=True)
    np.testing.assert_allclose(confidence, want_confidence, rtol=0, atol=1e-9)
    np.testing.assert_allclose(scores, want_scores, rtol=0, atol=1e-9)
    return len(keypoints)


def random_fields(rng: np.random.Generator, k: int, e: int, size: tuple[int, int], dtype) -> Fields:
    """Fields of random values: confidences skewed low (a few above the thresholds), vectors of a
    few cells (many pointing off the map), spreads 0.05-20 cells."""
    height, width = size

    def uniform(*shape):
        return (rng.random(shape) ** 3).astype(dtype)

    def spread(*shape):
        return np.exp(rng.uniform(-3.0, 3.0, shape)).astype(dtype)

    return Fields(
        cif_confidence=uniform(k, height, width),
        cif_vector=rng.normal(0.0, 2.0, (k, 2, height, width)).astype(dtype),
        cif_spread=spread(k, height, width),
        cif_scale=spread(k, height, width),
        caf_confidence=uniform(e, height, width),
        caf_vector=rng.normal(0.0, 4.0, (e, 2, 2, height, width)).astype(dtype),
        caf_spread=spread(e, 2, height, width),
        caf_scale=spread(e, 2, height, width),
    )


def test_the_crowd_overlaps_and_is_in_view(crowd):
    keypoints, visible = crowd
    assert boxes_overlap(keypoints) and (visible.sum(axis=1) >= 10).sum() >= 25


@pytest.mark.parametrize("options", OPTIONS)
def test_same_instances_from_the_targets_of_a_crowded_deck(crowd, codec, options):
    keypoints, visible = crowd
    fields = codec.target_fields(*codec.encode(keypoints, visible))  # float32, float64 spreads
    assert assert_same_instances(fields, codec.skeleton, options) >= min(25, options.max_instances)


def test_same_instances_with_hidden_keypoints(crowd, codec, rng):
    keypoints, visible = crowd
    hidden = visible & (rng.random(visible.shape) > 0.3)
    fields = codec.target_fields(*codec.encode(keypoints, hidden), spread=0.8)
    assert assert_same_instances(fields, codec.skeleton, DecodeOptions()) >= 20


@pytest.mark.parametrize("options", OPTIONS)
def test_same_instances_from_noisy_float32_fields(crowd, codec, rng, options):
    """The targets blurred like a network's output: confidences and vectors jittered, every field
    float32 (as patriot.models.pifpaf.network_fields gives them), spreads per cell."""
    keypoints, visible = crowd
    cif, caf = codec.encode(keypoints, visible)
    target = codec.target_fields(cif, caf)
    fields = Fields(
        cif_confidence=np.clip(
            target.cif_confidence + rng.normal(0, 0.15, target.cif_confidence.shape), 0, 1
        ),
        cif_vector=target.cif_vector + rng.normal(0, 0.3, target.cif_vector.shape),
        cif_spread=np.exp(rng.normal(-0.5, 0.5, target.cif_spread.shape)),
        cif_scale=target.cif_scale,
        caf_confidence=np.clip(
            target.caf_confidence + rng.normal(0, 0.15, target.caf_confidence.shape), 0, 1
        ),
        caf_vector=target.caf_vector + rng.normal(0, 0.3, target.caf_vector.shape),
        caf_spread=np.exp(rng.normal(-0.5, 0.5, target.caf_spread.shape)),
        caf_scale=target.caf_scale,
    )
    fields = Fields(**{name: value.astype(np.float32) for name, value in vars(fields).items()})
    assert assert_same_instances(fields, codec.skeleton, options) >= min(20, options.max_instances)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("seed", range(3))
def test_same_instances_from_random_fields(fa18, dtype, seed):
    fields = random_fields(np.random.default_rng(seed), 17, len(fa18.skeleton), (36, 64), dtype)
    for options in OPTIONS:
        assert assert_same_instances(fields, tuple(fa18.skeleton), options) > 0


def test_no_instances_from_empty_fields(fa18):
    fields = random_fields(np.random.default_rng(0), 17, len(fa18.skeleton), (20, 30), np.float32)
    fields.cif_confidence[:] = 0.0
    keypoints, confidence, scores = decode_instances(fields, tuple(fa18.skeleton))
    assert keypoints.shape == (0, 17, 2) and confidence.shape == (0, 17) and scores.shape == (0,)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_pairwise_sum_is_numpys_to_the_bit(dtype):
    rng = np.random.default_rng(0)
    for n in range(300):
        values = (rng.random(n) * rng.exponential(3.0, n)).astype(dtype)
        assert compiled._pairwise_sum(values) == values.sum()


def test_pruned_connection_search_is_the_exhaustive_argmax():
    """Random CAF vectors of one edge and query points: the search that stops at the reach of the
    best kernel so far finds numpy's argmax over every vector (first of equal ones)."""
    rng = np.random.default_rng(1)
    m = 400
    ends = rng.integers(0, 480, (m, 2, 2)) / 8.0  # in eighths of a cell: exact sums
    ends[20:40] = ends[:20]  # duplicates: ties go to the first row
    cells = np.stack([np.arange(m), np.zeros(m)], -1)[:, None]  # one row of m cells
    spreads = np.exp(rng.uniform(-2.0, 2.0, (m, 2))).astype(np.float32)
    confidence = rng.uniform(0.2, 1.0, m).astype(np.float32)
    fields = Fields(
        cif_confidence=np.zeros((1, 1, 1), np.float32),
        cif_vector=np.zeros((1, 2, 1, 1), np.float32),
        cif_spread=np.ones((1, 1, 1), np.float32),
        cif_scale=np.ones((1, 1, 1), np.float32),
        caf_confidence=confidence[None, None],
        caf_vector=np.moveaxis(ends - cells, 0, -1)[None, :, :, None],
        caf_spread=np.moveaxis(spreads, 0, -1)[None, :, None],
        caf_scale=np.ones((1, 2, 1, m), np.float32),
    )
    caf = compiled._caf_vectors(fields, 1, 0.1)
    limits = compiled._Limits(np.float32(0.2), np.float32(1e-3), np.float32(1e-3), 0.15, 0.2, 1.0, 2)
    np.testing.assert_array_equal(caf.ends, ends)
    for x, y in rng.uniform(-10.0, 70.0, (300, 2)):
        for end in (0, 1):
            kernel = caf.confidence * np.exp(
                -np.linalg.norm(caf.ends[:, end] - [x, y], axis=1) / np.maximum(caf.spreads[:, end], 1e-3)
            )
            best, best_kernel = compiled._best_connection(caf, 0, end, x, y, limits)
            # float64 on both sides; their exp and sqrt may differ by an ulp or two: ≲ 1e-15 relative
            assert best == int(kernel.argmax()) and best_kernel == pytest.approx(kernel.max(), rel=1e-14)


def test_an_unsaturated_cif_map_keeps_the_peak_a_wide_confidence_hides(fa18):
    """A keypoint seen by 5×5 cells (a network firing wider than the targets' radius) fills a
    plateau at 1 in the clipped map, whose maximum is then anywhere on it; without the clip the
    map peaks where the vectors point, and it agrees with the clipped map wherever that is below 1."""
    fields = random_fields(np.random.default_rng(0), 17, len(fa18.skeleton), (20, 30), np.float32)
    fields.cif_confidence[:] = 0.0
    keypoint = np.array([12.3, 9.6])  # field cells (x, y)
    for row in range(8, 13):
        for col in range(10, 15):
            fields.cif_confidence[3, row, col] = 0.95
            fields.cif_vector[3, :, row, col] = keypoint - [col, row]
    options = DecodeOptions(hr_factor=2)
    clipped = compiled.accumulate_cif(fields, options)
    summed = compiled.accumulate_cif(fields, options, saturate=False)
    assert summed[3].max() > 1.5 and (clipped[3] == 1.0).sum() > 4  # a plateau, where the sum has a peak
    row, col = np.unravel_index(summed[3].argmax(), summed[3].shape)
    assert np.hypot((col + 0.5) / 2 - 0.5 - keypoint[0], (row + 0.5) / 2 - 0.5 - keypoint[1]) <= 0.5
    below = summed < 1.0
    np.testing.assert_array_equal(clipped[below], summed[below])
