"""A recorded `patriot synth` command draws the same scenes today: the shipped weights' training
data is remade by its command (src/patriot/weights/records.py), so a change to the random mix
must not change a seed's scenes.

The reference is data D's own manifest (the first 24 scenes of the synth.json its command wrote,
tests/synth/data_d_scenes.json): each scene's layout, asset and aircraft counts, light, camera
effects, cameras and time steps. Every one is drawn from the scene's generator after its assets,
so any extra or missing draw among the assets shows as a different number downstream."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from patriot.geometry.rigs import load_rig
from patriot.synth.cameras import scale_camera
from patriot.synth.randomize import SynthOptions, random_scene

RECORD = json.loads((Path(__file__).parent / "data_d_scenes.json").read_text())


@pytest.fixture(scope="module")
def data_d():
    options = SynthOptions(**{k: v for k, v in RECORD["options"].items() if k != "progress"}, progress=False)
    rig = [scale_camera(c, options.scale) for c in load_rig(options.rig)]
    return options, rig, round(options.scenes * options.val_fraction)


@pytest.mark.parametrize("scene", RECORD["scenes"], ids=lambda scene: f"scene{scene['scene']}")
def test_data_d_command_draws_its_recorded_scene(data_d, scene):
    options, rig, n_val = data_d
    # JSON round trip: the manifest's floats as written
    assert json.loads(json.dumps(random_scene(scene["scene"], options, rig, n_val).summary())) == scene
