"""The Blender back end's tests need bpy (the ``photoreal`` extra, ``pip install --no-deps
bpy==4.5.15``; scripts/test.sh installs it). Where it is missing they skip, naming the install
command, but in CI (``$CI`` set), where scripts/test.sh must have installed it, they fail: the
Blender back end is never left untested there."""

from __future__ import annotations

import os

import pytest

from patriot.synth.blender_renderer import bpy_available

INSTALL = "pip install --no-deps bpy==4.5.15"


def require_bpy() -> None:
    """Skip the calling test when bpy is not installed; fail it instead under CI."""
    if bpy_available():
        return
    message = f"bpy is not installed ({INSTALL}; scripts/test.sh installs it): Blender back end untested"
    if os.environ.get("CI"):
        pytest.fail(message)
    pytest.skip(message)
