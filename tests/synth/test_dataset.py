"""A tiny render round trip: scenario → DIR → files, pycocotools, truth, labels that match the images."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest
from pycocotools.coco import COCO

from patriot.assets import load_aircraft
from patriot.cli import main
from patriot.geometry.camera import load_cameras, project_points
from patriot.io import read_jsonl
from patriot.synth.cameras import scale_camera
from patriot.synth.dataset import RenderOptions, render_scenario
from patriot.synth.scenario import load_scenario

SCENARIO = {
    "name": "tiny",
    "fps": 2,
    "duration_s": 1.0,
    "seed": 3,
    "assets": [
        {"id": "AC1", "class": "fa18", "side_number": "101",
         "keyframes": [{"t": 0, "x": 250, "y": 10, "yaw_deg": -30}, {"t": 1, "x": 254, "y": 8, "yaw_deg": -40}]},
        {"id": "AC2", "class": "fa18", "wings": "folded", "keyframes": [{"t": 0, "x": 270, "y": 25, "yaw_deg": 170}]},
        {"id": "P1", "class": "person", "keyframes": [{"t": 0, "x": 240, "y": 0, "yaw_deg": 90}]},
        {"id": "T1", "class": "tractor", "keyframes": [{"t": 0, "x": 245, "y": 20, "yaw_deg": 0}]},
    ],
}  # fmt: skip


@pytest.fixture(scope="module")
def rendered(tmp_path_factory, renderer):
    """The tiny scenario through pano_2 and fixed_fwd at scale 0.25 (480×270)."""
    out = tmp_path_factory.mktemp("render") / "tiny"
    scenario = load_scenario(json.loads(json.dumps(SCENARIO)))
    options = RenderOptions(scale=0.25, cameras=["pano_2", "fixed_fwd"], progress=False)
    summary = render_scenario(scenario, out, options)
    return out, scenario, summary


def test_layout_and_counts(rendered):
    out, _, summary = rendered
    assert summary.frames == 2 and summary.images == 4
    for camera in ("pano_2", "fixed_fwd"):
        for frame in range(2):
            image = cv2.imread(str(out / "frames" / camera / f"{frame:06d}.png"))
            assert image.shape == (270, 480, 3)
    truth = read_jsonl(out / "truth.jsonl")
    assert [line["frame"] for line in truth] == [0, 1] and all(line["camera"] is None for line in truth)
    ac1 = next(a for a in truth[1]["assets"] if a["id"] == "AC1")  # t = 0.5, half way
    assert (ac1["x"], ac1["y"], ac1["yaw_deg"], ac1["confidence"]) == (252.0, 9.0, -35.0, 1.0)
    assert {a["id"] for a in truth[0]["assets"]} == {"AC1", "AC2", "P1", "T1"}
    assert not list(out.parent.glob(".tiny.*"))  # the temporary build directory is gone


def test_cameras_json_holds_the_scaled_nominal_cameras(rendered):
    out, scenario, _ = rendered
    written = {c.name: c for c in load_cameras(out / "cameras.json")}
    for camera in scenario.cameras:
        if camera.name in written:
            expected = scale_camera(camera, 0.25)
            np.testing.assert_allclose(written[camera.name].K, expected.K)
            assert written[camera.name].K[0, 2] == pytest.approx((camera.K[0, 2] + 0.5) * 0.25 - 0.5)


def test_pycocotools_loads_the_annotations(rendered):
    out, _, summary = rendered
    coco = COCO(str(out / "annotations.json"))
    assert len(coco.getImgIds()) == 4 and len(coco.getAnnIds()) == summary.annotations
    fa18 = coco.loadCats(coco.getCatIds(catNms=["fa18"]))[0]
    assert len(fa18["keypoints"]) == 17 and min(min(p) for p in fa18["skeleton"]) == 1
    assert coco.loadCats(coco.getCatIds(catNms=["person"]))[0]["keypoints"] == []
    for annotation in coco.loadAnns(coco.getAnnIds()):
        image = coco.loadImgs(annotation["image_id"])[0]
        assert (out / image["file_name"]).exists() and image["camera"] in ("pano_2", "fixed_fwd")
        w, h = annotation["bbox"][2:]
        assert w > 0 and h > 0 and annotation["area"] > 0 and annotation["iscrowd"] == 0
        if annotation["asset_id"].startswith("AC"):
            assert len(annotation["keypoints"]) == 51 and annotation["wings"] in ("spread", "folded")
            assert annotation["num_keypoints"] == sum(v > 0 for v in annotation["keypoints"][2::3])
        else:
            assert annotation["keypoints"] == [] and annotation["num_keypoints"] == 0


def test_keypoints_are_the_projections_of_the_true_pose(rendered):
    """Float keypoints = project_points(written camera, model points at the truth pose), v > 0."""
    out, _, _ = rendered
    document = json.loads((out / "annotations.json").read_text())
    cameras = {c.name: c for c in load_cameras(out / "cameras.json")}
    images = {i["id"]: i for i in document["images"]}
    model = load_aircraft("fa18")
    checked = 0
    for annotation in document["annotations"]:
        if annotation["category_id"] != 1:
            continue
        pose = annotation["pose"]
        yaw = np.radians(pose["yaw_deg"])
        rotation = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
        points = model.points(annotation["wings"]) @ rotation.T + [pose["x"], pose["y"], 0.0]
        expected, _ = project_points(cameras[images[annotation["image_id"]]["camera"]], points)
        triplets = np.array(annotation["keypoints"]).reshape(17, 3)
        labelled = triplets[:, 2] > 0
        np.testing.assert_allclose(triplets[labelled, :2], expected[labelled], atol=1e-3)
        assert (triplets[~labelled] == 0).all()
        checked += labelled.sum()
    assert checked > 20


def test_visible_keypoints_lie_in_their_visible_box(rendered):
    """v = 2 keypoints lie within the box of the aircraft's visible pixels, give or take the 2 px a
    sharp tip (nose apex, a wingtip seen edge-on) can reach past the last pixel centre it covers."""
    out = rendered[0]
    document = json.loads((out / "annotations.json").read_text())
    visible = [a for a in document["annotations"] if a["category_id"] == 1 and a["num_keypoints"]]
    assert visible
    for annotation in visible:
        x, y, w, h = annotation["bbox"]
        triplets = np.array(annotation["keypoints"]).reshape(17, 3)
        for u, v, flag in triplets:
            if flag == 2:
                assert x - 2 <= u <= x + w + 2 and y - 2 <= v <= y + h + 2


def test_render_verb_and_bad_scenario(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**SCENARIO, "speed": 3}))
    assert main(["render", str(bad), "--out", str(tmp_path / "x")]) == 2
    assert "unknown key 'speed'" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()
