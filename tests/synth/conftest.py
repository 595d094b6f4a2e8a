"""Fixtures for the synthetic-world tests: one headless GL renderer shared by a test module."""

from __future__ import annotations

import pytest

from tests.egl import skip_without_egl


@pytest.fixture(scope="module")
def renderer():
    from patriot.synth.gl_renderer import GLRenderer

    skip_without_egl()
    gl = GLRenderer(shadow_size=512)
    yield gl
    gl.release()
