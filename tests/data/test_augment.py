"""The real-camera degradations of the training augmentation (low-sun cast, haze, motion blur, JPEG),
each against an independent OpenCV / NumPy / Pillow reference, and their seeding."""

from __future__ import annotations

import io
from dataclasses import replace

import cv2
import numpy as np
import pytest
from PIL import Image

from patriot.data.augment import (
    Augmentation,
    apply_haze,
    haze_airlight,
    jpeg_round_trip,
    motion_blur_kernel,
    sample_rng,
    warm_cast_gains,
)
from patriot.data.coco_dataset import DetectionDataset, load_coco
from patriot.training.tasks import DETECTOR_AUGMENTATION, detector_augmentation
from tests.models.tiny import toy_dataset

NOTHING = Augmentation.none()


def scene(seed: int = 0, shape: tuple[int, int] = (72, 128)) -> np.ndarray:
    """A smooth random BGR uint8 image (H, W, 3) with edges: blurred noise plus a bright bar."""
    rng = np.random.default_rng(seed)
    image = cv2.GaussianBlur(rng.integers(0, 256, (*shape, 3)).astype(np.uint8), (0, 0), 2.0)
    image[20:30, 40:90] = (230, 220, 210)
    return image


def only(**changes) -> Augmentation:
    return replace(NOTHING, **changes)


def test_warm_cast_scales_the_channels_as_a_low_sun_does():
    image = scene()
    got = only(warm_cast=1.0).photometric(image, sample_rng(3, 0, 7))
    draws = sample_rng(3, 0, 7)
    draws.random()  # the effect's coin
    s = draws.uniform(0.0, 0.3)
    expected = image.astype(np.float64) * np.array([1 - s, 1 - s / 3, 1 + s / 3])  # B, G, R
    # float32 products round to the same uint8 but for values within 1e-4 of a .0 boundary
    assert np.abs(got.astype(int) - np.clip(expected, 0, 255).astype(np.uint8)).max() <= 1
    assert got[..., 0].mean() < image[..., 0].mean() and got[..., 2].mean() >= image[..., 2].mean()
    np.testing.assert_allclose(warm_cast_gains(0.0), [1, 1, 1])
    np.testing.assert_allclose(warm_cast_gains(1.0), [0, 2 / 3, 4 / 3], rtol=1e-6)


def test_haze_blends_toward_a_grey_blue_airlight_and_scales_the_contrast():
    image = scene(1)
    got = only(haze=1.0).photometric(image, sample_rng(5, 2, 1)).astype(np.float64)
    draws = sample_rng(5, 2, 1)
    draws.random()
    amount = draws.uniform(0.0, 0.6)
    level = draws.uniform(150.0, 230.0)
    blue = draws.uniform(0.0, 25.0)
    t = 1.0 - amount
    airlight = np.array([level + blue, level, level - blue])
    expected = np.clip(image * t + airlight * (1 - t), 0, 255)
    # uint8 truncation of the float32 blend: at most one grey level below the exact value
    assert np.abs(got - np.floor(expected)).max() <= 1
    # Koschmieder with one transmission: every channel's spread shrinks by exactly t
    np.testing.assert_allclose(got.std(axis=(0, 1)), t * image.std(axis=(0, 1)), atol=0.6)
    # and toward blue: the hazed image's blue minus red is the airlight's share of 2·blue more
    shift = (got[..., 0] - got[..., 2]).mean() - t * (image[..., 0].astype(float) - image[..., 2]).mean()
    assert shift == pytest.approx((1 - t) * 2 * blue, abs=1.0)
    np.testing.assert_array_equal(haze_airlight(250.0, 20.0), [255.0, 250.0, 230.0])  # clipped
    np.testing.assert_allclose(apply_haze(np.full((2, 2, 3), 100.0, np.float32), 1.0, airlight), 100.0)


@pytest.mark.parametrize("length", [3, 7, 9])
def test_motion_blur_along_x_and_y_is_opencvs_box_filter(length):
    image = scene(2).astype(np.float32)
    along_x = cv2.filter2D(image, -1, motion_blur_kernel(length, 0.0))
    along_y = cv2.filter2D(image, -1, motion_blur_kernel(length, 90.0))
    # both use OpenCV's default reflected border; float32 sums of ≤ 9 terms agree to 1e-4 levels
    np.testing.assert_allclose(along_x, cv2.blur(image, (length, 1)), atol=1e-3)
    np.testing.assert_allclose(along_y, cv2.blur(image, (1, length)), atol=1e-3)


@pytest.mark.parametrize("angle", [0.0, 20.0, 45.0, 120.0, 170.0])
def test_motion_blur_kernel_is_a_centred_line_at_its_angle(angle):
    kernel = motion_blur_kernel(9, angle).astype(np.float64)
    assert kernel.sum() == pytest.approx(1.0, abs=1e-6)  # keeps the brightness
    ys, xs = np.mgrid[0:9, 0:9] - 4.0
    assert (kernel * xs).sum() == pytest.approx(0, abs=1e-6) and (kernel * ys).sum() == pytest.approx(
        0, abs=1e-6
    )
    # principal axis of the weights (second moments), image y down, counter-clockwise as seen
    cxx, cyy, cxy = (kernel * xs * xs).sum(), (kernel * ys * ys).sum(), (kernel * xs * ys).sum()
    axis = np.degrees(0.5 * np.arctan2(-2 * cxy, cxx - cyy)) % 180
    assert min(abs(axis - angle), 180 - abs(axis - angle)) < 2.0  # bilinear resampling of 9 px
    spread = np.sqrt(cxx + cyy)
    assert spread == pytest.approx(np.sqrt(np.mean(np.arange(-4, 5) ** 2)), rel=0.1)  # 9 px long
    with pytest.raises(ValueError, match="odd"):
        motion_blur_kernel(4, 0.0)


def test_motion_blur_smears_a_vertical_edge_only_across_it():
    image = np.zeros((40, 40, 3), np.uint8)
    image[:, 20:] = 200
    got = only(motion_blur=1.0, motion_blur_px=(7, 7)).photometric(image, sample_rng(0, 0, 0))
    draws = sample_rng(0, 0, 0)
    draws.random()
    draws.integers(3, 4)
    angle = draws.uniform(0.0, 180.0)
    expected = cv2.filter2D(image.astype(np.float32), -1, motion_blur_kernel(7, angle))
    assert np.abs(got.astype(float) - expected).max() <= 1  # uint8 truncation
    assert (got[20, :, 0] > 0).sum() > 20  # the edge is no longer a step
    flat = only(motion_blur=1.0).photometric(np.full((30, 30, 3), 77, np.uint8), sample_rng(1, 0, 0))
    assert np.abs(flat.astype(int) - 77).max() <= 1  # a uniform image stays uniform


@pytest.mark.parametrize("quality", [35, 60, 90])
def test_jpeg_round_trip_matches_pillows_encoder(quality):
    image = scene(3)
    got = jpeg_round_trip(image, quality)
    buffer = io.BytesIO()
    Image.fromarray(image[..., ::-1]).save(buffer, format="JPEG", quality=quality)
    reference = np.asarray(Image.open(io.BytesIO(buffer.getvalue())).convert("RGB"))[..., ::-1]
    # both are baseline libjpeg at the IJG quality scaling; decoders may round the IDCT and chroma
    # upsampling apart by a level or two, so compare the mean, well below the JPEG error itself
    assert np.abs(got.astype(int) - reference).mean() < 0.25
    assert got.shape == image.shape and got.dtype == np.uint8


def test_jpeg_loses_more_at_lower_quality_and_is_applied_last():
    image = scene(4)
    errors = [np.abs(jpeg_round_trip(image, q).astype(int) - image).mean() for q in (30, 60, 95)]
    assert errors[0] > errors[1] > errors[2] > 0
    augmentation = only(jpeg=1.0, jpeg_quality=(50, 50), noise=1.0)
    got = augmentation.photometric(image, sample_rng(2, 0, 0))
    # decoding the result's own JPEG again changes it far less than a fresh compression would
    again = np.abs(jpeg_round_trip(got, 50).astype(int) - got).mean()
    assert again < 0.5 * np.abs(jpeg_round_trip(image, 50).astype(int) - image).mean()


def test_the_same_seed_gives_the_same_image_and_another_seed_another():
    augmentation = detector_augmentation(1.0)
    image = scene(5)
    first = augmentation.photometric(image, sample_rng(4, 1, 9))
    np.testing.assert_array_equal(first, augmentation.photometric(image, sample_rng(4, 1, 9)))
    assert not np.array_equal(first, augmentation.photometric(image, sample_rng(4, 1, 10)))
    assert not np.array_equal(first, augmentation.photometric(image, sample_rng(5, 1, 9)))


def old_photometric(
    augmentation: Augmentation, image_bgr: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """The colour jitter, blur and noise as they were before the camera degradations existed: the
    reference that the recipes of the shipped weights still draw the same images."""
    image = image_bgr.astype(np.float32)
    grey = cv2.cvtColor(image_bgr, cv2.COLOR_BGR2GRAY).astype(np.float32)[..., None]
    image = grey + (image - grey) * (1.0 + rng.uniform(-augmentation.saturation, augmentation.saturation))
    factor = 1.0 + rng.uniform(-augmentation.contrast, augmentation.contrast)
    image = image.mean() + (image - image.mean()) * factor
    image = image * (1.0 + rng.uniform(-augmentation.brightness, augmentation.brightness))
    if rng.random() < augmentation.blur:
        image = cv2.GaussianBlur(image, (0, 0), rng.uniform(0.3, augmentation.blur_sigma))
    if rng.random() < augmentation.noise:
        sigma = rng.uniform(0.5, augmentation.noise_sigma)
        image = image + rng.normal(0.0, sigma, image.shape).astype(np.float32)
    return np.clip(image, 0, 255).astype(np.uint8)


def test_without_camera_effects_the_recipes_draw_the_images_they_drew_before():
    image = scene(6)
    assert detector_augmentation(0.0) == DETECTOR_AUGMENTATION
    for index in range(8):
        got = DETECTOR_AUGMENTATION.photometric(image, sample_rng(2, 0, index))
        np.testing.assert_array_equal(
            got, old_photometric(DETECTOR_AUGMENTATION, image, sample_rng(2, 0, index))
        )


def test_camera_effects_recolour_detector_images_but_leave_the_boxes(tmp_path):
    toy = load_coco(toy_dataset(tmp_path / "ds"))
    sizes = {"min_size": 180, "max_size": 320, "seed": 3}
    plain = DetectionDataset(toy, toy.class_names, augmentation=DETECTOR_AUGMENTATION, **sizes)
    degraded = DetectionDataset(toy, toy.class_names, augmentation=detector_augmentation(1.0), **sizes)
    changed = 0
    for index in range(len(plain)):
        image_a, target_a = plain[(1, index)]
        image_b, target_b = degraded[(1, index)]
        again, _ = degraded[(1, index)]
        assert bool((again == image_b).all())  # one (seed, epoch, index), one image
        assert bool((target_a["boxes"] == target_b["boxes"]).all())
        assert bool((target_a["labels"] == target_b["labels"]).all())
        changed += int(not bool((image_a == image_b).all()))
    assert changed == len(plain)
