"""patriot import: a CVAT-style COCO export round-trips into our layout; bad input is named."""

from __future__ import annotations

import copy
import json

import cv2
import numpy as np
import pytest
from pycocotools.coco import COCO

from patriot.assets import load_aircraft
from patriot.cli import main
from patriot.errors import PatriotError
from patriot.footage.coco_import import import_coco
from patriot.geometry.camera import Camera, look_at_rotation, save_cameras
from patriot.synth.coco import CATEGORY_IDS

NAMES = list(load_aircraft("fa18").keypoint_names)


@pytest.fixture
def export(tmp_path, rng):
    """A labelling tool's export: COCO pixel convention, its own category name and keypoint order."""
    position = np.array([190.0, -27.0, 31.0])
    R = look_at_rotation(position, np.array([250.0, 0.0, 0.0]))
    camera = Camera("cam_a", 64, 48, [[60, 0, 31.5], [0, 60, 23.5], [0, 0, 1]], np.zeros(5), R, -R @ position)
    save_cameras(tmp_path / "cameras.json", [camera])
    (tmp_path / "images").mkdir()
    order = list(rng.permutation(17))
    theirs = [NAMES[i] for i in order]
    images, annotations = [], []
    truth_keypoints = {}
    for k in range(3):
        name = f"shot_{10 + k:04d}.jpg"
        cv2.imwrite(str(tmp_path / "images" / name), np.full((48, 64, 3), 90, np.uint8))
        images.append({"id": k + 1, "file_name": name, "width": 64, "height": 48})
        ours = np.column_stack([rng.uniform(5, 58, 17), rng.uniform(5, 42, 17), rng.integers(0, 3, 17)])
        truth_keypoints[k + 1] = ours
        flat = []
        for i in order:  # in the export's order, COCO convention (+0.5)
            x, y, v = ours[i]
            flat += [x + 0.5, y + 0.5, int(v)] if v else [0, 0, 0]
        annotations.append(
            {"id": 100 + k, "image_id": k + 1, "category_id": 7, "bbox": [3.5, 4.5, 50, 30], "keypoints": flat,
             "num_keypoints": 0, "area": 1500, "iscrowd": 0, "attributes": {}, "pose": {"x": 250.0 + k, "y": 1.0, "yaw_deg": 30.0},
             "asset_id": "AC9"}
        )  # fmt: skip
    document = {
        "images": images,
        "annotations": annotations,
        "categories": [
            {"id": 7, "name": "hornet", "keypoints": theirs, "skeleton": []},
            {"id": 8, "name": "unused"},
        ],
    }
    (tmp_path / "labels.json").write_text(json.dumps(document))
    return tmp_path, document, truth_keypoints


def test_import_round_trip(export):
    root, _, truth_keypoints = export
    summary = import_coco(
        root / "labels.json", root / "cameras.json", root / "images", root / "out",
        camera="cam_a", class_map={"hornet": "fa18"}, fps=10.0, progress=False,
    )  # fmt: skip
    assert (summary.images, summary.annotations, summary.cameras, summary.truth_frames) == (
        3,
        3,
        ["cam_a"],
        3,
    )
    coco = COCO(str(root / "out" / "annotations.json"))
    for annotation in coco.loadAnns(coco.getAnnIds()):
        image = coco.loadImgs(annotation["image_id"])[0]
        assert image["file_name"] == f"frames/cam_a/{image['frame']:06d}.png" and image["frame"] in (
            10,
            11,
            12,
        )
        assert image["t"] == pytest.approx(image["frame"] / 10.0)
        assert cv2.imread(str(root / "out" / image["file_name"])).shape == (48, 64, 3)
        assert annotation["category_id"] == CATEGORY_IDS["fa18"] and annotation["bbox"] == [
            3.0,
            4.0,
            50.0,
            30.0,
        ]
        expected = truth_keypoints[annotation["image_id"]]
        got = np.array(annotation["keypoints"]).reshape(17, 3)
        np.testing.assert_allclose(got[:, 2], expected[:, 2])
        labelled = expected[:, 2] > 0
        np.testing.assert_allclose(got[labelled, :2], expected[labelled, :2], atol=1e-9)
        assert annotation["num_keypoints"] == labelled.sum()
    truth = [json.loads(line) for line in (root / "out" / "truth.jsonl").read_text().splitlines()]
    assert [t["frame"] for t in truth] == [10, 11, 12] and truth[1]["assets"][0]["x"] == 251.0


@pytest.mark.parametrize(
    ("edit", "named"),
    [
        (lambda d: d["categories"][0].update(name="plane"), "category 'plane' (id 7) is not an asset class"),
        (lambda d: d["categories"][0]["keypoints"].__setitem__(0, "beak"), "unknown keypoint 'beak'"),
        (lambda d: d["annotations"][0].update(bbox=[60, 40, 30, 30]), "outside the 64×48 image"),
        (lambda d: d["annotations"][1].update(image_id=99), "annotation 101: unknown image_id 99"),
        (lambda d: d["annotations"][2]["keypoints"].pop(), "50 keypoint numbers, expected 3 × 17"),
        (lambda d: d["images"][0].update(file_name="missing.jpg"), "no such file"),
        (lambda d: d["images"][0].update(width=640), "width/height 640×48 but the file is 64×48"),
        (lambda d: d["images"][1].update(camera="cam_z"), "no camera"),
        (lambda d: d["images"][1].update(camera=["cam_a"]), "no camera"),
        (lambda d: d["images"][1].update(t="noon"), "'t' must be a finite number"),
        (lambda d: d["categories"][1].update(id=[8]), "every category needs an integer 'id'"),
        (lambda d: d["categories"][0].update(keypoints="nose"), "'keypoints' must be a list of names"),
        (lambda d: d["annotations"][0].update(category_id=[7]), "unknown category_id [7]"),
        (lambda d: d["annotations"][0].update(image_id={"id": 1}), "unknown image_id {'id': 1}"),
        (
            lambda d: d["annotations"][0].update(bbox=[3.5, 4.5, float("nan"), 30]),
            "'bbox' must be [x, y, width",
        ),
        (lambda d: d["annotations"][0].update(keypoints=17), "'keypoints' must be a list of numbers"),
        (
            lambda d: d["annotations"][0]["keypoints"].__setitem__(0, float("nan")),
            "is not three finite numbers",
        ),
        (lambda d: d["annotations"][0].update(area=float("inf")), "'area' must be a non-negative number"),
        (lambda d: d["annotations"][0].update(id="a"), "'id' must be an integer"),
        (lambda d: d["annotations"][0].update(wings=7), "'wings' must be 'spread' or 'folded'"),
        (lambda d: d["annotations"][0]["pose"].pop("x"), "'pose' must be {x, y, yaw_deg}"),
        (lambda d: d["annotations"][0]["pose"].update(y=float("nan")), "'pose' must be {x, y, yaw_deg}"),
    ],
)
def test_bad_exports_are_one_line_errors_naming_the_field(export, edit, named):
    root, document, _ = export
    document = copy.deepcopy(document)
    edit(document)
    (root / "bad.json").write_text(json.dumps(document))
    with pytest.raises(PatriotError) as info:
        import_coco(root / "bad.json", root / "cameras.json", root / "images", root / "out",
                    camera=None if "camera" in document["images"][1] else "cam_a",
                    class_map={"hornet": "fa18"}, progress=False)  # fmt: skip
    assert named in str(info.value) and "\n" not in str(info.value)
    assert not (root / "out").exists()


def test_import_verb(export, capsys):
    root, _, _ = export
    argv = [
        "import",
        str(root / "labels.json"),
        "--cameras",
        str(root / "cameras.json"),
        "--images",
        str(root / "images"),
    ]
    assert (
        main([*argv, "--out", str(root / "o"), "--camera", "cam_a", "--class-map", "hornet=fa18", "--quiet"])
        == 0
    )
    assert "imported 3 images" in capsys.readouterr().out
    assert main([*argv, "--out", str(root / "p"), "--camera", "cam_a", "--class-map", "hornet"]) == 2
    assert "expected THEIRS=OURS" in capsys.readouterr().err


def test_import_refuses_a_foreign_out_and_one_holding_its_inputs(export, capsys):
    root, _, _ = export
    argv = ["import", str(root / "labels.json"), "--cameras", str(root / "cameras.json")]
    argv += ["--images", str(root / "images"), "--camera", "cam_a", "--class-map", "hornet=fa18", "--quiet"]
    for out, named in ((root / "images", "is the input"), (root, "contains the input")):
        assert main([*argv, "--out", str(out), "--force"]) == 2
        assert named in capsys.readouterr().err
    (root / "mine").mkdir()
    (root / "mine" / "a.txt").write_text("mine")
    assert main([*argv, "--out", str(root / "mine")]) == 2
    assert "not a PATRIOT output" in capsys.readouterr().err
    assert (root / "mine" / "a.txt").read_text() == "mine"
    assert main([*argv, "--out", str(root / "mine"), "--force"]) == 0
    assert not (root / "mine" / "a.txt").exists() and (root / "mine" / "annotations.json").exists()
    assert len(list((root / "images").iterdir())) == 3


def test_only_the_pose_fields_are_kept_from_an_annotation_pose(export):
    root, document, _ = export
    document["annotations"][0]["pose"]["note"] = float("nan")  # not JSON: must not be copied
    (root / "odd.json").write_text(json.dumps(document))
    import_coco(root / "odd.json", root / "cameras.json", root / "images", root / "out", camera="cam_a",
                class_map={"hornet": "fa18"}, progress=False)  # fmt: skip
    written = json.loads((root / "out" / "annotations.json").read_text(), parse_constant=pytest.fail)
    assert written["annotations"][0]["pose"] == {"x": 250.0, "y": 1.0, "yaw_deg": 30.0}
