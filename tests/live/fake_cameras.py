"""Cameras for the live tests without threads: a camera's newest frame is a function of the clock."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Frame:
    camera: str
    image: np.ndarray
    capture_t: float
    index: int


class ClockedCamera:
    """Frame i is captured at ``t0 + i / fps``; ``latest()`` is the newest captured by ``clock()``.
    ``cut(at_t)`` stops its delivery from that time (no frame captured after it), ``resume()``
    restarts it."""

    def __init__(self, name: str, clock: Callable[[], float], t0: float, fps: float = 10.0) -> None:
        self.name, self.clock, self.t0, self.fps = name, clock, t0, fps
        self.image = np.zeros((4, 6, 3), np.uint8)
        self.cut_at: float | None = None

    def latest(self) -> Frame | None:
        now = self.clock()
        if self.cut_at is not None:
            now = min(now, self.cut_at)
        index = math.floor((now - self.t0) * self.fps + 1e-9)
        if index < 0:
            return None
        return Frame(self.name, self.image, self.t0 + index / self.fps, index)

    peek = latest

    def cut(self, at_t: float) -> None:
        self.cut_at = at_t

    def resume(self) -> None:
        self.cut_at = None


class FakeClock:
    def __init__(self, t: float = 1000.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t
