"""The people detector in the top-down pipelines: its person boxes replace the detector's, the
aircraft and vehicles stay the detector's, and it is loaded exactly when its weights are there."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pytest
import torch

from patriot.errors import PatriotError
from patriot.models.checkpoint import Checkpoint, save_checkpoint
from patriot.models.detector import DetectorConfig
from patriot.models.people import build_people_detector
from patriot.pipelines.people_stage import PeopleStage, load_people_stage
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.topdown import DetectorStage
from patriot.records import Detections
from tests.models.test_people import TINY_PEOPLE
from tests.models.tiny import write_tiny_weights

CLASSES = ("fa18", "person", "tractor")
AIRCRAFT, PERSON, TRACTOR = (10.0, 10.0, 200.0, 120.0), (300.0, 40.0, 306.0, 60.0), (400.0, 50.0, 440.0, 70.0)


class FixedDetector(torch.nn.Module):
    """A Faster R-CNN stand-in: in every (3, H, W) input an F/A-18, a person and a tractor at fixed
    input-pixel boxes, all scored 0.9 (labels 1 + the class index)."""

    def forward(self, images: list[torch.Tensor]) -> list[dict[str, torch.Tensor]]:
        boxes = torch.tensor([AIRCRAFT, PERSON, TRACTOR])
        return [
            {"boxes": boxes, "scores": torch.full((3,), 0.9), "labels": torch.tensor([1, 2, 3])}
            for _ in images
        ]


@dataclass
class FixedPeople:
    """A people-stage stand-in: two people per camera at given frame boxes."""

    boxes: np.ndarray
    weights: str = "fixed"
    score_threshold: float = 0.4
    classes: tuple[str, ...] = ("person",)

    def thresholds(self) -> tuple[float, ...]:
        return (self.score_threshold,)

    def __call__(self, images: dict[str, np.ndarray]) -> dict[str, Detections]:
        return {name: Detections(name, self.boxes, [0.8, 0.5], ["person", "person"]) for name in images}


def stage(people=None) -> DetectorStage:
    config = DetectorConfig(class_names=CLASSES, min_size=540, max_size=960)
    return DetectorStage(FixedDetector(), config, torch.device("cpu"), share=False, people=people)


def test_person_boxes_come_from_the_people_stage_and_the_rest_from_the_detector():
    images = {"cam": np.zeros((540, 960, 3), dtype=np.uint8)}
    alone = stage()
    aircraft = alone(images)["cam"]
    assert alone.last_ground["cam"].class_names.count("person") == 1
    people_boxes = np.array([[500.0, 300.0, 508.0, 320.0], [600.0, 200.0, 604.0, 210.0]])
    with_people = stage(FixedPeople(people_boxes))
    assert with_people(images)["cam"].class_names == aircraft.class_names == ["fa18"]
    ground = with_people.last_ground["cam"]
    assert sorted(ground.class_names) == ["person", "person", "tractor"]
    person = np.array([c == "person" for c in ground.class_names])
    np.testing.assert_array_equal(ground.boxes[person], people_boxes)  # best first: 0.8 then 0.5
    np.testing.assert_allclose(ground.boxes[~person], [TRACTOR], atol=1e-4)  # input = frame px here


class PeaksNetwork(torch.nn.Module):
    """A people-network stand-in for a (B, 3, 544, 960) input: heatmap logits −10 everywhere but a
    person peak (+5) at cell (col 50, row 20) and a tractor peak at (col 100, row 40), sizes
    8×20 and 40×20 px, offsets half a cell."""

    def forward(self, images: torch.Tensor) -> dict[str, torch.Tensor]:
        batch, _, height, width = images.shape
        heatmap = torch.full((batch, 2, height // 4, width // 4), -10.0)
        heatmap[:, 0, 20, 50] = heatmap[:, 1, 40, 100] = 5.0
        box = torch.zeros(batch, 4, height // 4, width // 4)
        box[:, :, 20, 50] = torch.tensor([np.log(8.0), np.log(20.0), 0.5, 0.5])
        box[:, :, 40, 100] = torch.tensor([np.log(40.0), np.log(20.0), 0.5, 0.5])
        return {"heatmap": heatmap, "box": box}


def test_vehicle_boxes_come_from_the_people_stage_where_it_has_vehicle_classes():
    """A people stage of classes person + tractor (a stand-in network, decoded by the stage):
    the ground boxes' person and tractor are its peaks' boxes (centre (cell + ½)·4 − ½ px: the
    frame is 960 px wide, so input px are frame px), the detector's tractor is dropped, its
    aircraft stay."""
    config = replace(
        TINY_PEOPLE, input_width=960, classes=("person", "tractor"), class_score_thresholds=(0.5, 0.5)
    )
    people = PeopleStage(PeaksNetwork(), config, torch.device("cpu"), score_threshold=0.5)
    assert people.classes == ("person", "tractor")
    with_people = stage(people)
    images = {"cam": np.zeros((540, 960, 3), dtype=np.uint8)}
    assert with_people(images)["cam"].class_names == ["fa18"]
    ground = with_people.last_ground["cam"]
    assert sorted(ground.class_names) == ["person", "tractor"]
    by_class = {c: ground.boxes[i] for i, c in enumerate(ground.class_names)}
    # float32 exp/log of sizes ≤ 40 px: ≤ 1e-5 px off
    np.testing.assert_allclose(by_class["person"], [197.5, 71.5, 205.5, 91.5], atol=1e-3)
    np.testing.assert_allclose(by_class["tractor"], [381.5, 151.5, 421.5, 171.5], atol=1e-3)
    people.config = replace(config, class_score_thresholds=(0.5, 0.999))  # the tractor's own threshold
    with_people(images)
    assert with_people.last_ground["cam"].class_names == ["person"]


def tiny_people_weights(path, threshold=0.45):
    torch.manual_seed(0)
    config = replace(TINY_PEOPLE, score_threshold=threshold)
    model = build_people_detector(config)
    save_checkpoint(
        path, Checkpoint("people", config.to_json(), model.state_dict(), classes=["person"]), half=True
    )
    return path


def test_the_stage_loads_only_where_its_weights_are(tmp_path, monkeypatch):
    monkeypatch.setenv("PATRIOT_WEIGHTS", str(tmp_path / "empty"))
    assert load_people_stage(None, torch.device("cpu")) is None
    with pytest.raises(PatriotError, match=r"no people detector weights at .*patriot train people"):
        load_people_stage(tmp_path / "missing.pt", torch.device("cpu"))
    path = tiny_people_weights(tmp_path / "people.pt")
    loaded = load_people_stage(path, torch.device("cpu"))
    assert loaded.score_threshold == 0.45 and loaded.config.neck_channels == TINY_PEOPLE.neck_channels
    assert load_people_stage(path, torch.device("cpu"), 0.6).score_threshold == 0.6
    with pytest.raises(PatriotError, match=r"people score threshold 1\.5"):
        load_people_stage(path, torch.device("cpu"), 1.5)


def test_the_hrnet_pipeline_takes_people_from_the_people_detector_when_its_weights_ship(
    tmp_path, monkeypatch
):
    weights = write_tiny_weights(tmp_path / "weights")
    monkeypatch.setenv("PATRIOT_WEIGHTS", str(weights))
    assert build_pipeline("hrnet", device="cpu").detector.people is None
    tiny_people_weights(weights / "people.pt")
    pipeline = build_pipeline("hrnet", device="cpu")
    assert pipeline.detector.people is not None and pipeline.detector.people.weights.endswith("people.pt")
    assert build_pipeline("hrnet", device="cpu", people_detector=False).detector.people is None
    assert build_pipeline("encdec", device="cpu").detector.people is not None


@pytest.fixture(scope="module")
def crew_frames(tmp_path_factory):
    """The first 960×540 frame of the validation crew scenario from the three cameras that see its
    crew (seven crew boxes)."""
    from patriot.cli import main
    from patriot.data.coco_dataset import load_coco
    from tests.egl import skip_without_egl

    skip_without_egl()
    out = tmp_path_factory.mktemp("render") / "crew"
    scenario = "src/patriot/synth/scenarios/validation/val_crew_tow_bow.json"
    argv = ["render", scenario, "--out", str(out), "--scale", "0.5", "--max-frames", "1"]
    assert main([*argv, "--cameras", "pano_1", "pano_2", "fixed_fwd", "--quiet"]) == 0
    return load_coco(out)


def test_the_shipped_people_detector_finds_the_rendered_crew_at_their_truth_boxes(crew_frames, monkeypatch):
    """At its own threshold the shipped detector's validation recall is 0.81 with 0.25 false boxes
    a frame (data C): of seven crew boxes it must find at least five (IoU ≥ 0.3, one-to-one, with
    the renderer's boxes) and put at most one box where no one is."""
    from patriot.data.people import person_boxes
    from patriot.training.tasks_people import match_boxes

    monkeypatch.delenv("PATRIOT_WEIGHTS", raising=False)
    shipped = load_people_stage(None, torch.device("cpu"))
    assert shipped is not None, "people.pt ships in patriot/weights/"
    images = {crew_frames.images[i]["camera"]: crew_frames.read_image(i) for i in crew_frames.images}
    found = shipped(images)
    matched = false = truths = 0
    for image_id, info in crew_frames.images.items():
        truth, boxes = person_boxes(crew_frames, image_id), found[info["camera"]].boxes
        hits = int(match_boxes(truth, boxes, 0.3).sum())
        matched, false, truths = matched + hits, false + len(boxes) - hits, truths + len(truth)
    assert truths == 7
    assert matched >= 5 and false <= 1, (matched, false)


def test_the_people_stage_on_onnx_runtime_finds_torchs_boxes(crew_frames, tmp_path, monkeypatch):
    """The ONNX export (made into its own cache on first use) against the torch network on the same
    rendered frames: the same boxes, each within the export check's box tolerance (0.5 px; fp32
    torch and ONNX Runtime differ in summation order only, ~1e-4 px), the same scores to 1e-3 (the
    export check's relative limit on the heatmap)."""
    from patriot.runtime.export import BOX_TOLERANCE_PX
    from patriot.runtime.networks import OnnxNetwork

    monkeypatch.delenv("PATRIOT_WEIGHTS", raising=False)
    monkeypatch.setenv("PATRIOT_ONNX_CACHE", str(tmp_path))
    on_torch = load_people_stage(None, torch.device("cpu"))
    on_onnx = load_people_stage(None, torch.device("cpu"), runtime="onnx")
    assert isinstance(on_onnx.model, OnnxNetwork)
    images = {crew_frames.images[i]["camera"]: crew_frames.read_image(i) for i in crew_frames.images}
    theirs, ours = on_torch(images), on_onnx(images)
    assert list(tmp_path.glob("people-*.onnx")), "the export is made into the cache"
    assert sum(len(d.boxes) for d in theirs.values()) >= 5
    for name in images:
        assert len(ours[name].boxes) == len(theirs[name].boxes)
        np.testing.assert_allclose(ours[name].boxes, theirs[name].boxes, atol=BOX_TOLERANCE_PX)
        np.testing.assert_allclose(ours[name].confidence, theirs[name].confidence, atol=1e-3)
