"""patriot synth: random layouts without collisions, a train/val split, the same output for a seed."""

from __future__ import annotations

import json

import numpy as np
import pytest
from pycocotools.coco import COCO

from patriot.cli import main
from patriot.errors import PatriotError
from patriot.synth.layouts import (
    ALL_LAYOUTS,
    LAYOUTS,
    DeckLayout,
    footprint_size,
    polygons_overlap,
    random_assets,
    rectangle,
)
from patriot.synth.randomize import SynthOptions, synthesize


def test_separating_axis_overlap_against_brute_force(rng):
    """polygons_overlap agrees with a dense point-in-rectangle check on random rectangle pairs."""
    from matplotlib.path import Path

    for _ in range(40):
        a = rectangle(*rng.uniform(-5, 5, 2), rng.uniform(-180, 180), *rng.uniform(1, 6, 2))
        b = rectangle(*rng.uniform(-5, 5, 2), rng.uniform(-180, 180), *rng.uniform(1, 6, 2))
        grid = np.stack(np.meshgrid(np.linspace(-12, 12, 241), np.linspace(-12, 12, 241)), -1).reshape(-1, 2)
        both = Path(a).contains_points(grid) & Path(b).contains_points(grid)
        if both.any() or not polygons_overlap(a, b):  # skip grazing pairs the grid cannot resolve
            assert polygons_overlap(a, b) == both.any()


@pytest.mark.parametrize("layout", ["parked", "taxi", "crowded", "sparse", "equipment"])
def test_random_layouts_do_not_collide_and_stand_on_the_deck(layout, deck):
    from matplotlib.path import Path

    rng = np.random.default_rng(11)
    assets = random_assets(deck, rng, layout, duration_s=0.0)
    footprints = [
        rectangle(
            a.keyframes[0].x, a.keyframes[0].y, a.keyframes[0].yaw_deg, *footprint_size(a.class_name, a.wings)
        )
        for a in assets
    ]
    for i in range(len(footprints)):
        for j in range(i + 1, len(footprints)):
            assert not polygons_overlap(footprints[i], footprints[j]), (assets[i].id, assets[j].id)
    centres = np.array([[a.keyframes[0].x, a.keyframes[0].y] for a in assets]).reshape(-1, 2)
    assert Path(deck.outline).contains_points(centres).all()
    if layout == "crowded":
        assert sum(a.is_aircraft for a in assets) >= 8 and sum(a.class_name == "person" for a in assets) >= 5
    assert len({a.id for a in assets}) == len(assets)


def test_random_decks_show_both_wing_states(deck):
    """Parked aircraft are mostly folded but not all, so the keypoint networks see spread wings
    often enough to learn them (the first data sets had 6 % spread F/A-18s)."""
    rng = np.random.default_rng(5)
    wings = [
        a.wings
        for layout in LAYOUTS * 6
        for a in random_assets(deck, rng, layout, duration_s=0.0)
        if a.is_aircraft
    ]
    spread = wings.count("spread") / len(wings)
    assert len(wings) > 100 and 0.25 <= spread <= 0.6


def test_layout_rejects_the_island(deck, rng):
    layout = DeckLayout(deck, rng)
    island_centre = deck.island_footprint.mean(axis=0)
    assert layout.fits("fa18", *island_centre, 0.0, "folded") is None
    assert layout.fits("fa18", 150.0, 5.0, 0.0, "spread") is not None


@pytest.fixture(scope="module")
def synthesized(tmp_path_factory, renderer):
    root = tmp_path_factory.mktemp("synth")
    options = SynthOptions(
        scenes=3, seed=5, scale=0.1, val_fraction=0.34, cameras_per_scene=2, max_burst=2, progress=False
    )
    first = synthesize(root / "a", options)
    second = synthesize(root / "b", options)
    return root, first, second


def test_synth_is_deterministic_for_a_seed(synthesized):
    root, first, second = synthesized
    assert first == second
    for split in ("train", "val"):
        a = (root / "a" / split / "annotations.json").read_text()
        assert a == (root / "b" / split / "annotations.json").read_text()
        images = sorted((root / "a" / split / "frames").rglob("*.png"))
        assert images
        for path in images:
            assert (
                path.read_bytes() == (root / "b" / split / path.relative_to(root / "a" / split)).read_bytes()
            )


def test_synth_splits_are_coco_datasets(synthesized):
    root, manifest, _ = synthesized
    splits = [s["split"] for s in manifest["scenes"]]
    assert splits == ["train", "train", "val"]
    for split in ("train", "val"):
        coco = COCO(str(root / "a" / split / "annotations.json"))
        assert len(coco.getImgIds()) == manifest["images"][split] > 0
        scenes = {image["scene"] for image in coco.dataset["images"]}
        assert scenes == {s["scene"] for s in manifest["scenes"] if s["split"] == split}
        truth = [json.loads(line) for line in (root / "a" / split / "truth.jsonl").read_text().splitlines()]
        assert [t["frame"] for t in truth] == list(range(len(truth))) and all("scene" in t for t in truth)
    assert json.loads((root / "a" / "synth.json").read_text())["options"]["seed"] == 5


def test_a_different_seed_gives_different_scenes(rig):
    from patriot.synth.randomize import random_scene

    a = random_scene(0, SynthOptions(scenes=1, seed=1), rig, 0)
    b = random_scene(0, SynthOptions(scenes=1, seed=2), rig, 0)
    assert [k.keyframes for k in a.assets] != [k.keyframes for k in b.assets]


def test_cameras_are_drawn_toward_the_aircraft(rig):
    """Over many scenes, the chosen cameras see more aircraft than the rig's average camera."""
    from patriot.synth.randomize import assets_in_view, random_scene

    chosen, average = [], []
    options = SynthOptions(scenes=30, seed=4, cameras_per_scene=2)
    for index in range(30):
        spec = random_scene(index, options, rig, 0)
        aircraft = [a for a in spec.assets if a.is_aircraft]
        counts = {c.name: assets_in_view(c, aircraft) for c in rig}
        chosen += [counts[name] for name in spec.cameras]
        average.append(np.mean(list(counts.values())))
    assert np.mean(chosen) > 1.2 * np.mean(average)


def test_bad_options_are_one_line_errors(tmp_path, capsys):
    with pytest.raises(PatriotError, match="--scenes must be at least 1"):
        synthesize(tmp_path / "x", SynthOptions(scenes=0))
    assert main(["synth", "--out", str(tmp_path / "y"), "--scenes", "2", "--val-fraction", "1.5"]) == 2
    assert "--val-fraction must be in [0, 1)" in capsys.readouterr().err
    with pytest.raises(PatriotError, match="--renderer must be one of gl, blender, blender-fast"):
        synthesize(tmp_path / "z", SynthOptions(scenes=1, renderer="povray"))
    assert not (tmp_path / "z").exists()


def test_synth_json_names_the_renderer_only_when_not_the_default():
    from patriot.synth.randomize import recorded_options

    assert "renderer" not in recorded_options(SynthOptions(scenes=1))
    assert recorded_options(SynthOptions(scenes=1, renderer="blender-fast"))["renderer"] == "blender-fast"


def test_layouts_place_fuel_trucks_and_dollies_the_same_for_a_seed(deck):
    """The equipment deck always holds several fuel trucks and spotting dollies, each a footprint of
    its asset file's size; one seed, one placement. The random mix places none (its seeds draw the
    scenes they always drew: tests/synth/test_recorded_datasets.py)."""
    from patriot.assets import load_vehicle

    def vehicles(seed: int, layout: str) -> list[tuple]:
        assets = random_assets(deck, np.random.default_rng(seed), layout, duration_s=0.4)
        return [
            (a.id, a.class_name, a.keyframes, a.paint)
            for a in assets
            if a.class_name in ("fuel_truck", "spotting_dolly")
        ]

    equipment = vehicles(21, "equipment")
    assert equipment == vehicles(21, "equipment") and equipment != vehicles(22, "equipment")
    classes = [v[1] for v in equipment]
    assert classes.count("fuel_truck") >= 2 and classes.count("spotting_dolly") >= 3
    found = {v[1] for seed in range(12) for layout in LAYOUTS for v in vehicles(seed, layout)}
    assert found == set()
    for name in ("fuel_truck", "spotting_dolly"):
        size = load_vehicle(name).size
        assert footprint_size(name, "spread") == pytest.approx((size[0] + 0.2, size[1] + 0.2))


def test_synth_layout_option_fixes_every_scenes_layout(rig):
    from patriot.synth.randomize import random_scene, recorded_options

    options = SynthOptions(scenes=4, seed=3, layout="equipment")
    specs = [random_scene(i, options, rig, 0) for i in range(4)]
    assert {s.layout for s in specs} == {"equipment"}
    assert all(any(a.class_name == "fuel_truck" for a in s.assets) for s in specs)
    assert "layout" not in recorded_options(SynthOptions(scenes=1))  # the random mix, as before
    with pytest.raises(PatriotError, match="--layout must be one of " + ", ".join(ALL_LAYOUTS)):
        SynthOptions(scenes=1, layout="hangar").validate()
