"""Fixtures for the synthetic-world tests: one headless GL renderer shared by a test module."""

from __future__ import annotations

import pytest

from patriot.errors import PatriotError


@pytest.fixture(scope="module")
def renderer():
    from patriot.synth.gl_renderer import GLRenderer

    try:
        gl = GLRenderer(shadow_size=512)
    except PatriotError as exc:  # no EGL on this machine: say so instead of failing obscurely
        pytest.skip(str(exc))
    yield gl
    gl.release()
