"""People and tractors on a tiny render (`patriot render`, three cameras at half size): their boxes
placed on the deck against the renderer's truth, the oracle's people and tractor, `patriot track`
reporting a person with a track id, and the jerseys read at noon and at dusk."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from patriot.cli import main
from patriot.data.rendered import RenderedDataset
from patriot.geometry.ground_point import BoxEnds, place_upright
from patriot.pipelines.ground_assets import GroundAssetPlacer, GroundBox, fused_role
from patriot.pipelines.jersey import classify_jersey
from patriot.pipelines.registry import build_pipeline
from patriot.records import DeckPose
from tests.egl import skip_without_egl

JERSEYS = ("yellow", "blue", "green", "red", "purple", "brown", "white")
SPOTS = [(228, 4), (236, 8), (244, 0), (250, 10), (222, 14), (256, -4), (232, 20)]  # deck metres


def crew_scenario(sun_elevation_deg: float, sun_azimuth_deg: float) -> dict:
    """Seven crew members, one in each jersey (the first walking), and a tow tractor."""
    people = [
        {
            "id": colour,
            "class": "person",
            "paint": colour,
            "keyframes": [{"t": 0, "x": x, "y": y}, {"t": 0.4, "x": x + 0.4 * (colour == "yellow"), "y": y}],
        }
        for colour, (x, y) in zip(JERSEYS, SPOTS, strict=True)
    ]
    tractor = {"id": "TR1", "class": "tractor", "keyframes": [{"t": 0, "x": 236, "y": -10, "yaw_deg": 30}]}
    return {
        "name": "crew",
        "fps": 5,
        "duration_s": 1.0,
        "environment": {"sun_elevation_deg": sun_elevation_deg, "sun_azimuth_deg": sun_azimuth_deg},
        "rig": "island",
        "assets": [tractor, *people],
    }


def render(tmp_path_factory, name: str, scenario: dict, frames: int):
    skip_without_egl()
    folder = tmp_path_factory.mktemp(name)
    path = folder / "scenario.json"
    path.write_text(json.dumps(scenario))
    out = folder / "render"
    argv = ["render", str(path), "--out", str(out), "--scale", "0.5", "--max-frames", str(frames)]
    assert main([*argv, "--cameras", "pano_2", "pano_3", "fixed_fwd", "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def noon(tmp_path_factory):
    # 5 frames: a person track is confirmed by its fourth hit (lifecycle.PERSON_LIFECYCLE)
    return render(tmp_path_factory, "noon", crew_scenario(70.0, 150.0), frames=5)


@pytest.fixture(scope="module")
def dusk(tmp_path_factory):
    return render(tmp_path_factory, "dusk", crew_scenario(6.0, 250.0), frames=1)


def test_the_renderer_labels_every_person_with_a_box_and_a_role(noon):
    dataset = RenderedDataset(noon)
    first = dataset.frames()[0]
    assert {b.asset_id for b in first.boxes if b.class_name == "person"} == set(JERSEYS)
    roles = {a.id: a.role for a in first.truth.assets if a.class_name == "person"}
    assert roles == {colour: colour for colour in JERSEYS}


def test_foot_and_head_points_place_each_person_at_the_renderers_truth(noon):
    dataset = RenderedDataset(noon)
    for frame_set in dataset.frames():
        truth = {a.id: a for a in frame_set.truth.assets}
        for box in frame_set.boxes:
            if box.class_name != "person":
                continue
            placed = place_upright(dataset.camera_by_name[box.camera], box.bbox)
            error = math.hypot(placed.xy[0] - truth[box.asset_id].x, placed.xy[1] - truth[box.asset_id].y)
            # the box edges sit on a half-size image's pixel grid (±0.5 px ≈ 3–8 cm of range at
            # 40–70 m, more along the ray) and the mesh is a 1.79 m body with a 0.28 × 0.46 m
            # footprint placed as 1.8 m and a 0.12 m radius: 0.3 m bounds both
            assert error < 0.3, (frame_set.frame, box.camera, box.asset_id, error)
            foot_only = place_upright(dataset.camera_by_name[box.camera], box.bbox, BoxEnds(top=False))
            assert foot_only is not None and np.all(np.isfinite(foot_only.xy))


def test_the_oracle_emits_people_and_the_tractor_where_they_are(noon):
    dataset = RenderedDataset(noon)
    pipeline = build_pipeline("oracle", solver="deck", noise_px=0.0)
    frame_set = dataset.frames()[1]
    estimate = pipeline.process(frame_set, dataset.camera_by_name)
    people = [p for p in estimate.poses if p.class_name == "person"]
    tractors = [p for p in estimate.poses if p.class_name == "tractor"]
    assert len(people) == 7 and len(tractors) == 1  # one fused pose each, however many cameras
    for truth in frame_set.truth.assets:
        found = people if truth.class_name == "person" else tractors
        nearest = min(found, key=lambda p: math.hypot(p.x - truth.x, p.y - truth.y))
        # the placement's bound above (people), and a tractor box fitted by a 3.7 × 1.9 × 1.3 m
        # cuboid, its mesh's own extent, within the same
        assert math.hypot(nearest.x - truth.x, nearest.y - truth.y) < 0.3, truth.id
        assert len(nearest.cameras) >= 1
        if truth.class_name == "person":
            assert nearest.yaw_deg is None
            continue
        # one camera sees the tractor, 17 px long: its box leaves the heading's mirror solution
        # (tests/pipelines/test_support_vehicles.py has vehicles in two cameras); an axis given
        # (yaw modulo 180°) is within the vehicles' 5°
        if nearest.yaw_deg is not None:
            assert nearest.yaw_axis
            assert abs(math.remainder(nearest.yaw_deg - truth.yaw_deg, 180.0)) < 5.0


def test_patriot_track_reports_each_person_with_a_track_id_within_a_metre(noon, tmp_path):
    out = tmp_path / "poses.jsonl"
    assert main(["track", str(noon), "--pipeline", "oracle", "--out", str(out)]) == 0
    last = json.loads(out.read_text().splitlines()[-1])
    truth = RenderedDataset(noon).truth[last["frame"]]
    people = [a for a in last["assets"] if a["class"] == "person"]
    assert len({a["id"] for a in people}) == 7 and all(a["id"].startswith("T") for a in people)
    for true_pose in (a for a in truth.assets if a.class_name == "person"):
        nearest = min(people, key=lambda a: math.hypot(a["x"] - true_pose.x, a["y"] - true_pose.y))
        assert math.hypot(nearest["x"] - true_pose.x, nearest["y"] - true_pose.y) < 1.0
        assert nearest["state"] == "confirmed" and nearest["yaw_deg"] is None
    assert any(a["class"] == "tractor" for a in last["assets"])


@pytest.mark.parametrize("light", ["noon", "dusk"])
def test_jerseys_are_read_in_their_colour(light, request):
    dataset = RenderedDataset(request.getfixturevalue(light))
    readings = []
    for frame_set in dataset.frames():
        images = {name: cv2.imread(str(path)) for name, path in frame_set.image_paths.items()}
        for box in frame_set.boxes:
            if box.class_name == "person":
                readings.append((box.asset_id, classify_jersey(images[box.camera], box.bbox).role))
    assert len(readings) >= 12 * len(dataset)  # seven in fixed_fwd, five in pano_2, each frame
    wrong = [(truth, read) for truth, read in readings if read not in (truth, "unknown")]
    correct = sum(truth == read for truth, read in readings)
    assert wrong == []
    assert correct >= 0.85 * len(readings), readings


def test_the_fused_role_is_the_readings_weighed_majority():
    def reading(role: str, share: float) -> DeckPose:
        return DeckPose("c", "person", 0.0, 0.0, None, role=role, role_share=share)

    assert fused_role([reading("red", 0.9), reading("brown", 0.4), reading("brown", 0.4)]) == "red"
    assert fused_role([reading("unknown", 0.2)]) == "unknown"


def test_a_person_seen_by_two_cameras_is_fused_into_one(noon):
    dataset = RenderedDataset(noon)
    frame_set = dataset.frames()[0]
    boxes = [
        GroundBox(b.camera, b.class_name, b.bbox, 0.9, source=f"{b.camera}/{b.asset_id}")
        for b in frame_set.boxes
        if b.asset_id == "red"
    ]
    assert len(boxes) >= 2
    fused, camera_poses = GroundAssetPlacer()(boxes, dataset.camera_by_name)
    assert len(fused) == 1 and len(camera_poses) == len(boxes)
    # two independent readings of one asset: the fused confidence is "at least one is right"
    assert fused[0].confidence == pytest.approx(1 - 0.1 ** len(boxes))


def test_the_oracle_reads_each_persons_jersey_inside_its_labelled_box(noon):
    dataset = RenderedDataset(noon)
    frame_set = dataset.frames()[1]
    estimate = build_pipeline("oracle", solver="deck", noise_px=0.0).process(
        frame_set, dataset.camera_by_name
    )
    truth = {a.id: a for a in frame_set.truth.assets if a.class_name == "person"}
    people = [p for p in estimate.poses if p.class_name == "person"]
    assert "read_images" in estimate.stage_seconds
    roles = {}
    for person in people:
        nearest = min(truth.values(), key=lambda a: math.hypot(person.x - a.x, person.y - a.y))
        roles[nearest.role] = person.role
    # the classifier reads every jersey of this render in its colour or as unknown (the test above);
    # from the labelled boxes the oracle reads the same, fused over the cameras
    assert all(read in (colour, "unknown") for colour, read in roles.items()), roles
    assert sum(colour == read for colour, read in roles.items()) >= 6, roles


def test_a_labels_only_dataset_gives_the_oracle_no_roles_and_no_error(noon, tmp_path):
    for name in ("cameras.json", "truth.jsonl", "annotations.json"):
        (tmp_path / name).write_bytes((noon / name).read_bytes())
    dataset = RenderedDataset(tmp_path)  # the same labels, no frames/ folder
    estimate = build_pipeline("oracle", noise_px=0.0).process(dataset.frames()[1], dataset.camera_by_name)
    people = [p for p in estimate.poses if p.class_name == "person"]
    assert len(people) == 7 and all(p.role is None for p in people)


def test_tracked_oracle_people_report_their_jersey(noon, tmp_path):
    out = tmp_path / "poses.jsonl"
    assert main(["track", str(noon), "--pipeline", "oracle", "--out", str(out)]) == 0
    last = json.loads(out.read_text().splitlines()[-1])
    truth = RenderedDataset(noon).truth[last["frame"]]
    people = [a for a in last["assets"] if a["class"] == "person"]
    for true_pose in (a for a in truth.assets if a.class_name == "person"):
        nearest = min(people, key=lambda a: math.hypot(a["x"] - true_pose.x, a["y"] - true_pose.y))
        assert nearest["role"] in (true_pose.role, "unknown"), (true_pose.id, nearest["role"])
    assert sum(a["role"] != "unknown" for a in people) >= 6


def test_patriot_eval_prints_the_people_and_vehicle_rows_with_the_roles(noon, tmp_path, capsys):
    args = ["eval", str(noon), "--pipelines", "oracle", "--solvers", "deck", "--oracle-noise", "0.5"]
    assert main([*args, "--out", str(tmp_path / "report")]) == 0
    lines = capsys.readouterr().out.splitlines()
    header = next(line for line in lines if line.startswith("Pipeline") and "Role correct %" in line)
    columns = [c.strip() for c in header.split("  ") if c.strip()]
    rows = {tuple(line.split()[:4]): line.split() for line in lines}
    person, tractor = (rows[("oracle", "σ=0.5px", "[deck]", name)] for name in ("person", "tractor"))
    # the seven crew, each read in its colour (the jersey tests above): no wrong role
    assert person[3:5] == ["person", "7"] and person[-1] == "0.0"
    assert float(person[-4]) > 0 and columns[-1] == "Role wrong %"
    assert tractor[3:5] == ["tractor", "1"]
