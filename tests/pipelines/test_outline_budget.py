"""The outline refinement of a whole time step: its aircraft on a thread pool give the serial
poses, and a crowded deck stays within the step's fit budget (pipelines/outline_budget.py).

The crowded deck is tests/data/crowded_deck.json (33 aircraft in three rows) rendered at half size
in four cameras; the counts asserted are fits, never seconds."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from patriot.assets import aircraft_classes
from patriot.cli import main
from patriot.data.rendered import RenderedDataset
from patriot.pipelines.outline import OutlineConfig, OutlineRefiner
from patriot.pipelines.outline_budget import STAGE_ORDER, OutlineWork, Stage, StepBudget, run_searches
from patriot.pipelines.outline_stage import refine_estimate_poses
from patriot.records import DeckPose
from tests.pose_fields import carried

CROWDED = Path(__file__).parents[1] / "data" / "crowded_deck.json"
CAMERAS = ["pano_2", "pano_4", "fixed_fwd", "fixed_aft"]


@pytest.fixture(scope="module")
def deck(tmp_path_factory):
    """The crowded deck's frame 0: cameras, images, the true aircraft and the solver's stand-in
    (each true pose pushed by 0.3 m and 1.5° σ, seeded)."""
    out = tmp_path_factory.mktemp("render") / "crowded"
    argv = ["render", str(CROWDED), "--out", str(out), "--scale", "0.5", "--max-frames", "1"]
    if main([*argv, "--cameras", *CAMERAS, "--quiet"]) != 0:
        pytest.skip("patriot render cannot run here (no EGL?)")
    dataset = RenderedDataset(out)
    frame = dataset.frames()[0]
    images = {name: cv2.imread(str(path)) for name, path in frame.image_paths.items()}
    aircraft = set(aircraft_classes())
    truth = [a for a in frame.truth.assets if a.class_name in aircraft]
    rng = np.random.default_rng(0)
    solved = [
        replace(
            a,
            x=a.x + rng.normal(0, 0.3),
            y=a.y + rng.normal(0, 0.3),
            yaw_deg=a.yaw_deg + rng.normal(0, 1.5),
            covariance=np.eye(3) * 0.01,
        )
        for a in truth
    ]
    return dataset.camera_by_name, images, truth, solved


def _same(a: DeckPose, b: DeckPose) -> bool:
    """Bit for bit: position, heading, covariance and every other field."""
    return (
        (a.x, a.y, a.yaw_deg) == (b.x, b.y, b.yaw_deg)
        and np.array_equal(a.covariance, b.covariance)
        and carried(a) == carried(b)
    )


def test_the_crowded_deck_is_crowded_and_in_view(deck):
    cameras, images, truth, solved = deck
    assert len(truth) >= 30
    assert all(OutlineRefiner.views_of(p, images, cameras) for p in solved)


def test_several_aircraft_on_two_workers_get_the_serial_poses(deck):
    """Eight neighbours (they occlude one another), seven of them tracked (the tracker's
    predictions at the truth), no budget: one of them fits from no start near its pose and goes
    through the turns and the sweep; two threads give the serial poses."""
    cameras, images, truth, solved = deck
    some, priors = solved[:8], [t for i, t in enumerate(truth[:8]) if i != 3]
    serial, parallel = (
        OutlineRefiner(OutlineConfig(workers=workers, max_fits_per_step=None)).refine(
            some, images, cameras, priors
        )
        for workers in (1, 2)
    )
    assert sum(p.outline_px is not None for p in serial.poses) >= 6
    assert serial.work.fits > len(some) + len(OutlineConfig().sweep_turns_deg)  # retries ran
    assert all(_same(a, b) for a, b in zip(serial.poses, parallel.poses, strict=True))
    assert serial.work.fits == parallel.work.fits and serial.work.cut == serial.work.unrefined == 0


def test_a_crowded_deck_stays_within_the_fit_budget(deck):
    """With fits for one start per aircraft and a few more, every aircraft gets the fit from its
    own pose and the budget cuts only retries; on two workers the same fits run and the same
    poses come out (the fit budget is spent in the same order)."""
    cameras, images, _, solved = deck
    budget = len(solved) + 8
    results = [
        OutlineRefiner(OutlineConfig(workers=workers, max_fits_per_step=budget)).refine(
            solved, images, cameras
        )
        for workers in (1, 2)
    ]
    serial, parallel = results
    assert serial.work.fits <= budget and serial.work.aircraft == len(solved)
    assert serial.work.unrefined == 0 and "own" not in serial.work.stages_cut
    assert serial.work.cut > 0 and set(serial.work.stages_cut) <= {"turns", "slide", "sweep"}
    assert serial.work == replace(parallel.work, seconds=serial.work.seconds)
    assert all(_same(a, b) for a, b in zip(serial.poses, parallel.poses, strict=True))
    cut = [p for p in serial.poses if p.outline == "cut"]
    assert len(cut) == serial.work.cut


def test_beyond_the_budget_the_aircraft_keep_their_solver_poses(deck):
    """The tracker's predictions at the truth, the solver's poses pushed: with fits for ten, the
    ten farthest from their prediction are searched, the others keep the solver's pose, marked."""
    cameras, images, truth, solved = deck
    disagreement = [
        max(math.hypot(s.x - t.x, s.y - t.y) / 0.5, abs(s.yaw_deg - t.yaw_deg) / 1.0)
        for s, t in zip(solved, truth, strict=True)
    ]
    first = set(np.argsort(disagreement)[::-1][:10])
    config = OutlineConfig(max_fits_per_step=10)
    stages, counts = {}, {}
    refined = refine_estimate_poses(
        OutlineRefiner(config), solved, images, cameras, stages, priors=truth, stage_counts=counts
    )
    assert counts == {
        "outline_fits": 10,
        "outline_cut": counts["outline_cut"],
        "outline_unrefined": 23,
        "outline_unexplained": 0,
        "outline_held": 0,
    }
    assert stages["outline"] > 0
    for index, (pose, given) in enumerate(zip(refined, solved, strict=True)):
        if index in first:
            assert pose.outline != "unrefined"
        else:
            assert pose.outline == "unrefined"
            assert (pose.x, pose.y, pose.yaw_deg) == (given.x, given.y, given.yaw_deg)
            assert np.array_equal(pose.covariance, given.covariance) and pose.outline_px is None


@pytest.mark.parametrize("config", [OutlineConfig(max_fits_per_step=0), OutlineConfig(budget_s=0.0)])
def test_a_budget_of_nothing_refines_nothing(deck, config):
    cameras, images, _, solved = deck
    result = OutlineRefiner(config).refine(solved, images, cameras)
    assert result.work.fits == 0 and result.work.unrefined == len(solved)
    for pose, given in zip(result.poses, solved, strict=True):
        assert (pose.x, pose.y, pose.yaw_deg) == (given.x, given.y, given.yaw_deg)
        assert carried(pose) == carried(given, outline="unrefined")


def _scripted(name: str, stages: list[Stage], log: list[tuple[str, str]]):
    """A search that asks for ``stages`` in turn, logging (name, kind) for each it runs; ends with
    a pose whose id is ``name`` and whose side number says where it stopped."""
    for stage in stages:
        if not (yield stage):
            return DeckPose(name, "fa18", 0.0, 0.0, 0.0, side_number=stage.kind)
        log.append((name, stage.kind))
    return DeckPose(name, "fa18", 0.0, 0.0, 0.0)


@pytest.mark.parametrize("workers", [1, 2])
def test_every_search_gets_its_cheap_stages_before_any_gets_an_expensive_one(workers):
    """Searches in priority order: A (a new aircraft: own, turns, slide, sweep), B (own, prior),
    C (own, turns, slide): with 12 fits, the three own fits, B's prior and A's and C's turns run
    (12 - 3 - 1 - 8 = 0 left), the slides and A's sweep do not."""
    log: list[tuple[str, str]] = []
    a = [Stage("own", 1), Stage("turns", 4), Stage("slide", 20), Stage("sweep", 14)]
    b = [Stage("own", 1), Stage("prior", 1)]
    c = [Stage("own", 1), Stage("turns", 4), Stage("slide", 20)]
    searches = [_scripted("A", a, log), _scripted("B", b, log), _scripted("C", c, log)]
    work = OutlineWork()
    poses = run_searches(searches, StepBudget(12, None, 0.0), workers, work)
    assert [p.id for p in poses] == ["A", "B", "C"]
    assert [p.side_number for p in poses] == ["slide", None, "slide"]
    assert sorted(log) == sorted(
        [("A", "own"), ("B", "own"), ("C", "own"), ("B", "prior"), ("A", "turns"), ("C", "turns")]
    )
    kinds = [STAGE_ORDER.index(kind) for _, kind in log]
    assert kinds == sorted(kinds)
    assert (work.fits, work.cut, work.unrefined, work.stages_cut) == (12, 2, 0, {"slide": 2})


def test_the_first_in_priority_order_get_the_last_fits():
    log: list[tuple[str, str]] = []
    searches = [_scripted(name, [Stage("own", 1)], log) for name in "ABCD"]
    work = OutlineWork()
    poses = run_searches(searches, StepBudget(2, None, 0.0), 1, work)
    assert log == [("A", "own"), ("B", "own")]
    assert [p.side_number for p in poses] == [None, None, "own", "own"]
    assert (work.fits, work.unrefined) == (2, 2)
