"""Time steps from the cameras' newest frames: sync tolerance, waiting for a lagging camera,
stale cameras, and dropping rather than queueing."""

from __future__ import annotations

import pytest

from patriot.live.steps import StepAssembler
from tests.live.fake_cameras import ClockedCamera, FakeClock


def _assembler(clock: FakeClock, offsets: dict[str, float], **options: float) -> StepAssembler:
    readers = {name: ClockedCamera(name, clock, t0=1000.0 + offset) for name, offset in offsets.items()}
    return StepAssembler(readers, clock=clock, **options)


def test_synchronised_cameras_make_one_step_per_frame_with_no_skew():
    clock = FakeClock(1000.0)
    assembler = _assembler(clock, {"a": 0.0, "b": 0.0})
    step = assembler.next_step()
    assert step is not None and set(step.frames) == {"a", "b"} and step.frame == 0
    assert step.skew_s == 0.0 and step.capture_t == 1000.0
    assert assembler.next_step() is None  # nothing new until the next frame
    clock.t = 1000.1
    step = assembler.next_step()
    assert step is not None and step.frame == 1 and set(step.frames) == {"a", "b"}


def test_a_lagging_camera_is_waited_for_at_most_the_tolerance():
    clock = FakeClock(1000.0)
    assembler = _assembler(clock, {"a": 0.0, "b": 0.05}, tolerance_s=0.04)
    clock.t = 1000.06  # b's frame 0 is captured at 1000.05, a's at 1000.0
    first = assembler.next_step()
    # a's frame is 0.05 s older than b's, beyond 0.04 s: the step keeps the newest (b) alone
    assert first is not None and set(first.frames) == {"b"}
    assert assembler.late == 1
    clock.t = 1000.10  # a's frame 1 (1000.10) is new; b's next (1000.15) is not captured yet
    assert assembler.next_step() is None  # b is live, so its frame is waited for
    clock.t = 1000.145  # a's new frame has waited 0.045 s > 0.04 s: go without b
    step = assembler.next_step()
    assert step is not None and set(step.frames) == {"a"}


def test_frames_within_the_tolerance_form_one_step_and_report_their_skew():
    clock = FakeClock(1000.0)
    assembler = _assembler(clock, {"a": 0.0, "b": 0.03}, tolerance_s=0.05)
    clock.t = 1000.031
    step = assembler.next_step()
    assert step is not None and set(step.frames) == {"a", "b"}
    assert step.skew_s == pytest.approx(0.03, abs=1e-9)
    assert step.capture_t == pytest.approx(1000.0)


def test_a_stale_camera_is_left_out_and_reported_and_not_waited_for():
    clock = FakeClock(1000.0)
    assembler = _assembler(clock, {"a": 0.0, "b": 0.0}, stale_after_s=1.0)
    assembler.readers["b"].cut(1000.0)
    assert assembler.next_step() is not None
    clock.t = 1001.5
    step = assembler.next_step()
    assert step is not None and set(step.frames) == {"a"}
    health = {camera.name: camera for camera in step.cameras}
    assert health["b"].stale and not health["b"].in_step and health["b"].age_s == pytest.approx(1.5)
    assert not health["a"].stale and health["a"].in_step


def test_the_newest_frame_is_taken_and_the_ones_between_are_dropped():
    clock = FakeClock(1000.0)
    assembler = _assembler(clock, {"a": 0.0})
    assert assembler.next_step().frame == 0
    clock.t = 1000.55  # frames 1..5 were captured meanwhile
    assert assembler.next_step().frame == 5
    assert assembler.next_step() is None


def test_no_frames_yet_is_no_step_and_every_camera_stale():
    clock = FakeClock(999.0)
    assembler = _assembler(clock, {"a": 0.0, "b": 0.0})
    assert assembler.next_step() is None
    assert all(camera.stale and camera.age_s is None for camera in assembler.cameras_now())


def test_the_first_step_waits_for_every_camera_s_first_frame_up_to_the_stale_time():
    clock = FakeClock(1000.0)
    assembler = _assembler(clock, {"a": 0.0, "b": 0.3}, stale_after_s=1.0)
    assert assembler.next_step() is None  # b has no frame yet
    clock.t = 1000.3
    step = assembler.next_step()
    assert step is not None and set(step.frames) == {"a", "b"} and step.skew_s == 0.0
    never = _assembler(FakeClock(1000.0), {"a": 0.0, "b": 5.0}, stale_after_s=1.0)
    assert never.next_step() is None
    never.clock.t = 1001.01  # b has delivered nothing for the stale time: go without it
    step = never.next_step()
    assert step is not None and set(step.frames) == {"a"}


def test_unsynchronised_cameras_at_5_fps_are_in_every_step_with_the_default_tolerance():
    clock = FakeClock(1000.0)
    readers = {
        "a": ClockedCamera("a", clock, t0=1000.0, fps=5.0),
        "b": ClockedCamera("b", clock, t0=1000.15, fps=5.0),  # 0.15 s out of phase: most of a period
    }
    assembler = StepAssembler(readers, clock=clock)
    steps = []
    for tick in range(1, 400):  # a slow pipeline looking every 0.37 s for 148 s
        clock.t = 1000.0 + 0.37 * tick
        step = assembler.next_step()
        if step is not None:
            steps.append(step)
    assert len(steps) > 300 and all(set(step.frames) == {"a", "b"} for step in steps)
    assert max(step.skew_s for step in steps) <= 0.2 + 1e-9  # at most one frame period apart
