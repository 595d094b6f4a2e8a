"""The outline's per-track scale memory (:mod:`patriot.pipelines.outline_scale_memory`): a tracked
nominal airframe skips the scale fit once it has been confirmed at the model's scales, with the
very poses of a refiner that runs it every step; a perturbed airframe runs it every step; the
record follows the track, its type and wing state."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from patriot.pipelines.outline import OutlineConfig, OutlineRefiner
from patriot.pipelines.outline_scale_memory import ScaleMemory
from patriot.records import DeckPose
from tests.pipelines.test_outline_scale_fit import _pushed, nominal, perturbed  # noqa: F401 (fixtures)

STEPS = 16


def _counting(refiner: OutlineRefiner) -> list[int]:
    """Wrap the refiner's scale fit to count its calls (one per trusted fit that runs it)."""
    calls: list[int] = []
    scale_fit = refiner._with_scales

    def counted(*args, **kwargs):
        calls.append(1)
        return scale_fit(*args, **kwargs)

    refiner._with_scales = counted
    return calls


def _track(scene, config: OutlineConfig, steps: int = STEPS) -> tuple[list[DeckPose], list[int]]:
    """The same frame refined ``steps`` times from a pushed start with a tracked prediction (track
    "T1" at the truth), as a parked aircraft's time steps are; the poses and the scale fits run
    at each step."""
    cameras, images, truth = scene
    refiner = OutlineRefiner(config)
    calls = _counting(refiner)
    prior = replace(truth, id="T1")
    poses, per_step = [], []
    for _ in range(steps):
        before = len(calls)
        poses.append(refiner([_pushed(truth)], images, cameras, [prior])[0])
        per_step.append(len(calls) - before)
    return poses, per_step


def test_a_tracked_nominal_airframe_skips_the_scale_fit_once_confirmed_with_unchanged_poses(nominal):  # noqa: F811
    """Three scale fits at the model's scales confirm the track; the next ten steps skip it, the
    fourteenth checks again. A nominal airframe's scale fit is never kept (its departure is under
    ``min_scale_departure``), so the poses are exactly those of a refiner that fits the scales at
    every step."""
    config = OutlineConfig(workers=1)
    assert (config.scale_confirmations, config.scale_skip_steps) == (3, 10)
    remembered, calls = _track(nominal, config)
    every, every_calls = _track(nominal, replace(config, scale_skip_steps=0))
    assert every_calls == [1] * STEPS
    assert calls == [1, 1, 1] + [0] * 10 + [1] + [0] * 2
    for ours, theirs in zip(remembered, every, strict=True):
        assert ours.outline_px is not None and ours.outline_scales is None
        assert (ours.x, ours.y, ours.yaw_deg) == (theirs.x, theirs.y, theirs.yaw_deg)
        np.testing.assert_array_equal(ours.covariance, theirs.covariance)


def test_a_perturbed_airframe_runs_the_scale_fit_every_step(perturbed):  # noqa: F811
    """The airframe is 3–3.5 % off its model: each step's scale fit is kept, so none confirms the
    track at the model's scales and every step fits the scales."""
    poses, calls = _track(perturbed, OutlineConfig(workers=1), steps=6)
    assert calls == [1] * 6
    assert all(pose.outline_scales is not None for pose in poses)


def _pose(
    track: str | None = "T1", class_name: str = "fa18", wings: str = "spread"
) -> tuple[DeckPose, DeckPose | None]:
    pose = DeckPose("fa18-x", class_name, 100.0, 0.0, 30.0, wings=wings)
    prior = None if track is None else replace(pose, id=track)
    return pose, prior


def _settled(scales: tuple[float, float] | None) -> DeckPose:
    return replace(_pose()[0], outline_px=0.5, outline_scales=scales)


def test_the_memory_confirms_renews_and_ends_by_its_checks():
    memory = ScaleMemory(confirmations=2, skip_steps=3)
    pose, prior = _pose()
    key = ScaleMemory.key(pose, prior)
    ran = []
    for settled_scales in [None, None, None, None, None, None, (1.03, 0.97), None]:
        memory.begin_step([prior])
        fits = memory.fits_scales(key)
        ran.append(fits)
        memory.record(key, fits, _settled(settled_scales if fits else None))
    # two checks confirm, three steps skip, a check renews (the 6th step), ...
    assert ran == [True, True, False, False, False, True, False, False]
    memory = ScaleMemory(confirmations=2, skip_steps=3)
    for settled_scales in [None, (1.03, 0.97), None]:  # a kept scale fit starts the count again
        memory.begin_step([prior])
        assert memory.fits_scales(key)
        memory.record(key, True, _settled(settled_scales))
    memory.begin_step([prior])
    assert memory.fits_scales(key)


def test_the_record_follows_the_track_its_type_and_wings_and_forgets_lost_tracks():
    memory = ScaleMemory(confirmations=1, skip_steps=5)
    pose, prior = _pose()
    memory.begin_step([prior])
    memory.record(ScaleMemory.key(pose, prior), True, _settled(None))
    assert not memory.fits_scales(ScaleMemory.key(pose, prior))
    folded, folded_prior = _pose(wings="folded")
    assert memory.fits_scales(ScaleMemory.key(folded, folded_prior))  # another model: another question
    assert ScaleMemory.key(*_pose(track=None)) is None and memory.fits_scales(None)  # a new aircraft
    memory.begin_step([replace(prior, id="T2")])  # T1 is no longer predicted
    assert memory.fits_scales(ScaleMemory.key(pose, prior))
    assert not ScaleMemory(confirmations=0, skip_steps=5).enabled
    untrusted = replace(_pose()[0], outline_px=None)
    memory = ScaleMemory(confirmations=1, skip_steps=5)
    memory.record(ScaleMemory.key(pose, prior), True, untrusted)  # no fit: nothing learnt
    assert memory.fits_scales(ScaleMemory.key(pose, prior))
