"""The one reason a renderer test may skip: a system library the headless renderer loads is not
installed. moderngl's EGL back end (glcontext) finds libEGL and libGL with
:func:`ctypes.util.find_library` and fails to create a context when either is absent; with both
present, any renderer error is a failure of the test that met it."""

from __future__ import annotations

import ctypes.util

import pytest

LIBRARIES = {"EGL": "libegl1", "GL": "libgl1"}  # glcontext's names → the Debian/Ubuntu package


def missing_egl_libraries() -> list[str]:
    """The renderer's system libraries this machine lacks, as ``libEGL`` / ``libGL``."""
    return [f"lib{name}" for name in LIBRARIES if ctypes.util.find_library(name) is None]


def skip_without_egl() -> None:
    """Skip the calling test, naming the library, when libEGL or libGL is not installed."""
    missing = missing_egl_libraries()
    if missing:
        packages = " ".join(LIBRARIES[name.removeprefix("lib")] for name in missing)
        pytest.skip(
            f"{' and '.join(missing)} not found (ctypes.util.find_library): the headless renderer "
            f"needs it (Debian/Ubuntu: apt install {packages} libgl1-mesa-dri)"
        )
