"""Airframe perturbations: seeded, recorded, drawn by both back ends, labelled as rendered."""

from __future__ import annotations

import copy
import json

import cv2
import numpy as np
import pytest

from patriot.assets import load_aircraft
from patriot.errors import PatriotError
from patriot.geometry.camera import load_cameras, project_points
from patriot.synth.dataset import RenderOptions, render_scenario
from patriot.synth.meshes import asset_mesh
from patriot.synth.meshes.airframe import Airframe, draw_airframe
from patriot.synth.scenario import load_scenario
from patriot.synth.scene import pose_matrix
from tests.blender import require_bpy
from tests.egl import skip_without_egl

# one parked F/A-18 in front of the island's pano_2 camera
SCENARIO = {
    "name": "airframe-test",
    "seed": 3,
    "rig": "island",
    "assets": [
        {
            "id": "AC201",
            "class": "fa18",
            "side_number": "201",
            "keyframes": [{"t": 0, "x": 276.0, "y": 22.0, "yaw_deg": -70}],
        }
    ],
}
CAMERA = "pano_2"
FA18_TAIL_BASE_M = 1.9  # the fa18 tail-height scale acts above this height, aft of x = -4 m


def _with(airframe=None, airframes=None):
    data = copy.deepcopy(SCENARIO)
    if airframe is not None:
        data["assets"][0]["airframe"] = airframe
    if airframes is not None:
        data["airframes"] = airframes
    return data


def _render(tmp_path, name, data):
    skip_without_egl()
    out = tmp_path / name
    options = RenderOptions(scale=0.5, cameras=[CAMERA], max_frames=1, progress=False)
    render_scenario(load_scenario(data), out, options)
    return out


def _keypoints(out):
    (annotation,) = json.loads((out / "annotations.json").read_text())["annotations"]
    triplets = np.array(annotation["keypoints"], dtype=float).reshape(-1, 3)
    return triplets


def _image(out):
    return cv2.imread(str(out / "frames" / CAMERA / "000000.png"))


def _truth_airframe(out):
    line = json.loads((out / "truth.jsonl").read_text().splitlines()[0])
    return line["assets"][0].get("airframe")


def test_a_drawn_airframe_depends_on_the_seed_and_the_id_only():
    first = draw_airframe("fa18", "AC201", 5, parked=True)
    assert draw_airframe("fa18", "AC201", 5, parked=True) == first
    others = {draw_airframe("fa18", "AC201", seed, parked=True) for seed in range(6, 12)}
    assert len(others) > 1 and first not in others  # continuous scales: equal draws do not happen
    assert draw_airframe("fa18", "AC999", 5, parked=True) != first
    for airframe in others:
        for scale in (airframe.length_scale, airframe.span_scale, airframe.tail_scale):
            assert 0.02 - 1e-9 <= abs(scale - 1.0) <= 0.04 + 1e-9


def test_a_moving_aircraft_is_never_drawn_tied_down_or_with_its_canopy_open():
    drawn = [draw_airframe("fa18", f"AC{i}", 1, parked=False) for i in range(40)]
    assert not any(a.tie_downs or a.canopy_open for a in drawn)
    assert any(a.tie_downs for a in (draw_airframe("fa18", f"AC{i}", 1, parked=True) for i in range(40)))


def test_the_scenario_switch_draws_the_same_airframes_every_time_and_records_them():
    data = _with(airframes={"perturb": True, "seed": 21})
    first, again = load_scenario(data), load_scenario(copy.deepcopy(data))
    assert first.assets[0].airframe is not None
    assert first.assets[0].airframe == again.assets[0].airframe
    other = load_scenario(_with(airframes={"perturb": True, "seed": 22}))
    assert other.assets[0].airframe != first.assets[0].airframe
    (pose,) = first.poses_at(0.0)
    assert pose.airframe == first.assets[0].airframe.record()
    assert pose.to_json()["airframe"]["length_scale"] == first.assets[0].airframe.length_scale


def test_an_assets_keys_override_the_draw():
    data = _with(airframe={"length_scale": 1.1, "stores": []}, airframes={"perturb": True, "seed": 21})
    airframe = load_scenario(data).assets[0].airframe
    drawn = load_scenario(_with(airframes={"perturb": True, "seed": 21})).assets[0].airframe
    assert airframe.length_scale == 1.1 and airframe.stores == ()
    assert airframe.span_scale == drawn.span_scale


@pytest.mark.parametrize(
    ("airframe", "words"),
    [
        ({"stores": ["bombs"]}, "carries no store 'bombs'"),
        ({"length_scale": 1.5}, "length_scale"),
        ({"wings": 3}, "wings"),
    ],
)
def test_a_bad_airframe_is_one_line_naming_it(airframe, words):
    with pytest.raises(PatriotError, match=words) as error:
        load_scenario(_with(airframe=airframe))
    assert "\n" not in str(error.value)


def test_tie_downs_on_a_moving_aircraft_and_a_canopy_on_an_e2_are_refused():
    moving = _with(airframe={"tie_downs": True})
    moving["assets"][0]["keyframes"].append({"t": 2, "x": 280.0, "y": 20.0, "yaw_deg": -70})
    with pytest.raises(PatriotError, match="parked aircraft only"):
        load_scenario(moving)
    e2 = _with(airframe={"canopy_open": True})
    e2["assets"][0]["class"] = "e2"
    with pytest.raises(PatriotError, match="fa18 only"):
        load_scenario(e2)


def test_the_blender_back_end_draws_the_same_perturbed_mesh():
    require_bpy()
    from patriot.synth.blender_renderer import ship_mesh

    airframe = Airframe(1.03, 0.97, 1.02, ("wing_tanks",), True, True, True)
    key = ("fa18", "spread", "201", airframe)
    perturbed, nominal = ship_mesh(key, "nimitz"), asset_mesh("fa18", "spread", "201")
    assert perturbed.n_triangles > nominal.n_triangles
    np.testing.assert_array_equal(perturbed.positions, asset_mesh(*key).positions)


def test_the_switch_off_renders_exactly_as_without_the_key(tmp_path):
    plain = _render(tmp_path, "plain", _with())
    off = _render(tmp_path, "off", _with(airframes={"perturb": False, "seed": 9}))
    files = sorted(p.relative_to(plain) for p in plain.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(off) for p in off.rglob("*") if p.is_file())
    assert any(f.suffix == ".png" for f in files)
    for name in files:
        assert (plain / name).read_bytes() == (off / name).read_bytes(), name


def test_part_scales_move_the_labelled_keypoints_as_recorded(tmp_path):
    """Reference: the nominal keypoint file's points, x times the recorded length scale, y times the
    span scale, the fin tips' height over the tail base times the tail scale, projected through
    the camera of cameras.json (no calibration jitter here, so it is the one that shot)."""
    out = _render(
        tmp_path, "scaled", _with(airframe={"length_scale": 1.04, "span_scale": 0.97, "tail_scale": 1.035})
    )
    recorded = _truth_airframe(out)
    model = load_aircraft("fa18")
    nominal = np.array(model.points("spread"), dtype=float)
    expected = nominal.copy()
    fins = np.array([name.startswith("fin_tip") for name in model.keypoint_names])
    expected[fins, 2] = FA18_TAIL_BASE_M + (nominal[fins, 2] - FA18_TAIL_BASE_M) * recorded["tail_scale"]
    expected[:, 0] *= recorded["length_scale"]
    expected[:, 1] *= recorded["span_scale"]
    (camera,) = [c for c in load_cameras(out / "cameras.json") if c.name == CAMERA]
    placed = pose_matrix(276.0, 22.0, -70.0)
    pixels, _ = project_points(camera, expected @ placed[:3, :3].T + placed[:3, 3])
    nominal_pixels, _ = project_points(camera, nominal @ placed[:3, :3].T + placed[:3, 3])
    labelled = _keypoints(out)
    shown = labelled[:, 2] > 0
    assert shown.sum() >= 10
    # labels are written to 1e-6 px (coco.keypoint_triplets) and both sides are float64
    np.testing.assert_allclose(labelled[shown, :2], pixels[shown], atol=1e-4)
    moved = np.linalg.norm(pixels[shown] - nominal_pixels[shown], axis=1)
    assert moved.max() > 1.0  # the scales move the labels by pixels: the comparison can fail


def test_stores_change_the_image_but_not_the_keypoints(tmp_path):
    plain = _render(tmp_path, "plain", _with())
    stores = {"stores": ["wing_tanks", "centre_tank"], "antennas": True, "tie_downs": True}
    loaded = _render(tmp_path, "loaded", _with(airframe=stores))
    before, after = _keypoints(plain), _keypoints(loaded)
    both = (before[:, 2] > 0) & (after[:, 2] > 0)  # a tank may hide a keypoint: its v then changes
    assert both.sum() >= 10
    np.testing.assert_array_equal(before[both, :2], after[both, :2])
    difference = np.abs(_image(plain).astype(int) - _image(loaded).astype(int)).max(axis=2)
    assert (difference > 10).sum() > 100  # tanks, chocks, chains and blades in hundreds of pixels
    assert _truth_airframe(plain) is None
    assert _truth_airframe(loaded)["stores"] == ["wing_tanks", "centre_tank"]


def test_an_open_canopy_moves_the_canopy_keypoint_only(tmp_path):
    plain = _render(tmp_path, "plain", _with())
    opened = _render(tmp_path, "open", _with(airframe={"canopy_open": True}))
    before, after = _keypoints(plain), _keypoints(opened)
    canopy = list(load_aircraft("fa18").keypoint_names).index("canopy")
    others = (np.arange(len(before)) != canopy) & (before[:, 2] > 0) & (after[:, 2] > 0)
    np.testing.assert_array_equal(before[others, :2], after[others, :2])
    assert np.linalg.norm(before[canopy, :2] - after[canopy, :2]) > 1.0


def test_synth_scenes_with_perturbed_airframes_keep_their_layout_and_record_the_airframes():
    from patriot.geometry.rigs import load_rig
    from patriot.synth.randomize import SynthOptions, random_scene, recorded_options, truth_pose

    rig = load_rig("island")
    plain = random_scene(0, SynthOptions(scenes=1, seed=4), rig, 0)
    perturbed = random_scene(0, SynthOptions(scenes=1, seed=4, perturb_airframes=True), rig, 0)
    again = random_scene(0, SynthOptions(scenes=1, seed=4, perturb_airframes=True), rig, 0)
    assert [a.keyframes for a in plain.assets] == [a.keyframes for a in perturbed.assets]
    assert plain.cameras == perturbed.cameras and plain.environment == perturbed.environment
    assert all(a.airframe is None for a in plain.assets)
    aircraft = [a for a in perturbed.assets if a.is_aircraft]
    assert aircraft and all(a.airframe is not None for a in aircraft)
    assert [a.airframe for a in perturbed.assets] == [a.airframe for a in again.assets]
    assert truth_pose(aircraft[0], 0.0).airframe == aircraft[0].airframe.record()
    assert "perturb_airframes" not in recorded_options(SynthOptions(scenes=1))


def test_the_gl_renderer_frees_a_perturbed_airframe_once_no_scene_draws_it(renderer):
    from patriot.records import DeckPose
    from patriot.synth.scenario import Environment, Keyframe, ScenarioAsset
    from patriot.synth.scene import asset_mesh_key, build_scene

    pose = DeckPose("AC1", "fa18", 250.0, 10.0, 0.0, 1.0)
    keys = []
    for scale in (1.02, 1.03):
        asset = ScenarioAsset("AC1", "fa18", (Keyframe(0, 250.0, 10.0),), airframe=Airframe(scale))
        renderer.prepare(build_scene([asset], [pose], Environment()))
        keys.append(asset_mesh_key(asset))
    assert keys[1] in renderer._meshes and keys[0] not in renderer._meshes
