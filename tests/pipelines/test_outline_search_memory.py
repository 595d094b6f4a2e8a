"""The outline's per-track search memory (:mod:`patriot.pipelines.outline_search_memory`): a tracked
aircraft whose wide search found no trusted fit is held to its narrow fits while it stays where
it was, with the very poses of a refiner that searches wide every step; it searches wide again
once it moves or turns beyond the bounds or its hold runs out, and a held search still finds the
aircraft the moment its outline fits from where it is."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from patriot.geometry.rigs import load_rig
from patriot.pipelines.outline import OutlineConfig, OutlineRefiner
from patriot.pipelines.outline_search_memory import SearchMemory, SearchOutcome
from patriot.records import DeckPose, wrap_deg
from tests.pipelines.test_outline_scale_fit import _pushed, nominal  # noqa: F401 (fixtures)

# a parked F/A-18 on the island rig's deck, in view of pano_2 and fixed_fwd
AIRCRAFT = DeckPose("D0", "fa18", 276.0, 22.0, -70.0, 0.9, np.eye(3) * 0.01, wings="spread")
CAMERAS = {camera.name: camera for camera in load_rig("island") if camera.name in ("pano_2", "fixed_fwd")}


def _edgeless_images() -> dict[str, np.ndarray]:
    """Each camera's frame as a flat grey deck under 2-level sensor noise: no outline edge
    anywhere, so no start of any search can find a trusted fit."""
    rng = np.random.default_rng(0)
    return {
        name: np.clip(90 + rng.normal(0, 2, (camera.height, camera.width, 3)), 0, 255).astype(np.uint8)
        for name, camera in CAMERAS.items()
    }


def _steps(config: OutlineConfig, places: list[tuple[float, float]], images) -> tuple[list[int], list]:
    """The aircraft refined once per time step at each of ``places`` (a shift in x, m, and a turn,
    deg, from AIRCRAFT; the tracker's prediction, track "T1", at the keypoint pose); the fits run
    and the poses of each step."""
    refiner = OutlineRefiner(config)
    fits, poses = [], []
    for shift, turn in places:
        pose = replace(AIRCRAFT, x=AIRCRAFT.x + shift, yaw_deg=AIRCRAFT.yaw_deg + turn)
        result = refiner.refine([pose], images, CAMERAS, [replace(pose, id="T1")])
        fits.append(result.work.fits)
        poses.append(result.poses[0])
    return fits, poses


def test_an_aircraft_no_start_fits_is_searched_wide_once_per_hold_with_unchanged_poses():
    """No edges: every wide search fails. Held, the search runs the fits from the pose (both wing
    states) and the prediction only; it goes wide again where the aircraft moved 0.6 m (over
    ``search_hold_m``), where it turned 2.5° (over ``search_hold_deg``) and once the ten held
    steps have run out. A refiner without the memory runs the wide search every step, and the
    poses are the same."""
    config = OutlineConfig(workers=1)
    assert (config.search_hold_steps, config.search_hold_m, config.search_hold_deg) == (10, 0.5, 2.0)
    places = [(0.0, 0.0)] * 4 + [(0.6, 0.0)] * 3 + [(0.6, 2.5)] * 12
    wide = 3 + len(config.retry_turns_deg) + len(config.sweep_turns_deg)  # own, other wings, prior
    narrow = 3
    images = _edgeless_images()
    fits, poses = _steps(config, places, images)
    every, every_poses = _steps(replace(config, search_hold_steps=0), places, images)
    assert every == [wide] * len(places)
    assert fits == [wide] + [narrow] * 3 + [wide] + [narrow] * 2 + [wide] + [narrow] * 10 + [wide]
    for ours, theirs in zip(poses, every_poses, strict=True):
        assert ours.outline_px is None and theirs.outline_px is None
        assert (ours.x, ours.y, ours.yaw_deg) == (theirs.x, theirs.y, theirs.yaw_deg)


def test_a_held_search_finds_the_aircraft_once_its_outline_fits(nominal):  # noqa: F811
    """The rendered aircraft's frames with the edges wiped for three steps (every wide search
    fails, then the track is held), then as rendered: the first held step with the outline in
    view fits it from the pose, as the refiner that searches wide every step does, and ends the
    hold."""
    cameras, images, truth = nominal
    flat = {name: np.full_like(image, 90) for name, image in images.items()}
    start = _pushed(truth)
    prior = replace(truth, id="T1")
    config = OutlineConfig(workers=1)
    remembering, every = OutlineRefiner(config), OutlineRefiner(replace(config, search_hold_steps=0))
    for _ in range(3):
        held = remembering.refine([start], flat, cameras, [prior])
        every.refine([start], flat, cameras, [prior])
    assert held.work.held == 1 and held.work.fits == 3
    found = remembering.refine([start], images, cameras, [prior])
    theirs = every.refine([start], images, cameras, [prior]).poses[0]
    ours = found.poses[0]
    assert found.work.held == 1 and ours.outline_px is not None
    assert (ours.x, ours.y, ours.yaw_deg) == (theirs.x, theirs.y, theirs.yaw_deg)
    # against the renderer's truth: within the SPEC's 1 m and 0.5° (the fit is the refiner's own,
    # the same with or without the memory; how close it lands is test_outline_rendered.py's part)
    assert math.hypot(ours.x - truth.x, ours.y - truth.y) < 1.0
    assert abs(wrap_deg(ours.yaw_deg - truth.yaw_deg)) < 0.5
    assert not remembering.search_memory.failed  # the hold ended with the trusted fit


def _memory() -> SearchMemory:
    return SearchMemory(hold_steps=3, within_m=0.5, within_deg=2.0)


FAILED = SearchOutcome(ended=True, found_nothing=True)


def test_the_hold_watches_the_keypoint_pose_as_well_as_the_prediction():
    memory = _memory()
    pose, prior = AIRCRAFT, replace(AIRCRAFT, id="T1")
    key = SearchMemory.key(pose, prior)
    memory.begin_step([prior])
    assert memory.searches_wide(key, pose, prior)
    memory.record(key, True, FAILED, pose, prior)
    assert not memory.searches_wide(key, replace(pose, x=pose.x + 0.4), prior)
    assert memory.searches_wide(key, replace(pose, x=pose.x + 0.6), prior)  # the keypoints moved
    assert memory.searches_wide(key, replace(pose, yaw_deg=pose.yaw_deg - 3.0), prior)
    assert memory.searches_wide(key, pose, replace(prior, y=prior.y + 0.6))  # the prediction moved
    assert memory.searches_wide(key, pose, replace(prior, yaw_deg=prior.yaw_deg + 2.5))


def test_the_record_follows_the_track_its_type_and_wings_and_forgets_lost_tracks():
    memory = _memory()
    pose, prior = AIRCRAFT, replace(AIRCRAFT, id="T1")
    key = SearchMemory.key(pose, prior)
    memory.record(key, True, FAILED, pose, prior)
    assert not memory.searches_wide(key, pose, prior)
    folded = replace(pose, wings="folded")
    assert memory.searches_wide(SearchMemory.key(folded, prior), folded, prior)  # another model
    assert SearchMemory.key(pose, None) is None and memory.searches_wide(None, pose, None)  # new aircraft
    memory.begin_step([replace(prior, id="T2")])  # T1 is no longer predicted
    assert memory.searches_wide(key, pose, prior)
    assert not SearchMemory(hold_steps=0, within_m=0.5, within_deg=2.0).enabled


def test_a_stopped_search_teaches_nothing_and_a_trusted_fit_ends_the_hold():
    pose, prior = AIRCRAFT, replace(AIRCRAFT, id="T1")
    key = SearchMemory.key(pose, prior)
    memory = _memory()
    memory.record(key, True, SearchOutcome(ended=False, found_nothing=True), pose, prior)  # budget
    assert memory.searches_wide(key, pose, prior)
    memory.record(key, True, FAILED, pose, prior)
    memory.record(key, False, SearchOutcome(ended=True, found_nothing=False), pose, prior)
    assert memory.searches_wide(key, pose, prior)
    memory.record(key, True, FAILED, pose, prior)  # held three steps, then wide again
    held = []
    for _ in range(4):
        wide = memory.searches_wide(key, pose, prior)
        held.append(not wide)
        memory.record(key, wide, FAILED, pose, prior)
    assert held == [True, True, True, False]
