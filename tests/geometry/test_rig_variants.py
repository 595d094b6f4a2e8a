"""Changed copies of cameras: turned down about the image axis, or placed to look at a point."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from patriot.geometry.rig_variants import camera_like, pitch_down


@pytest.mark.parametrize("degrees", [5.0, 10.0, -3.0])
def test_pitch_down_turns_about_the_image_x_axis(rig, degrees):
    for camera in rig:
        turned = pitch_down(camera, degrees)
        np.testing.assert_allclose(turned.center, camera.center, atol=1e-9)  # metres, float round-off
        np.testing.assert_allclose(turned.R[0], camera.R[0], atol=1e-12)  # the image x axis stays
        angle = np.degrees(np.arccos(np.clip(turned.R[2] @ camera.R[2], -1, 1)))
        assert angle == pytest.approx(abs(degrees), abs=1e-6)
        # downward: the forward axis gains the old image-down axis' direction
        assert np.sign(turned.R[2] @ camera.R[1]) == np.sign(degrees)
        # the shipped cameras have a level x axis, so their depression grows by exactly δ
        old, new = (np.degrees(np.arcsin(-r[2, 2])) for r in (camera.R, turned.R))
        assert new - old == pytest.approx(degrees, abs=1e-6)


def test_camera_like_looks_at_its_target(rig):
    lens = rig[5]
    target = np.array([192.0, 0.0, 0.0])
    camera = camera_like("third", lens, np.array([192.0, -22.5, 28.0]), target)
    pixel = cv2.projectPoints(target[None], camera.rvec, camera.t, camera.K, camera.dist)[0].reshape(2)
    np.testing.assert_allclose(pixel, camera.K[:2, 2], atol=1e-6)  # the target at the principal point
    assert (camera.width, camera.height) == (lens.width, lens.height)
    np.testing.assert_array_equal(camera.K, lens.K)
    assert abs(camera.R[0, 2]) < 1e-12  # upright: the image x axis is level
