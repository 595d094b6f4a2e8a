"""The people detector's training: exact resume, the train verb's errors before any work, the
threshold its validation chooses, and a tiny network trained on a rendered frame that then finds
the renderer's people at their truth boxes."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import torch

from patriot.cli import main
from patriot.data.coco_dataset import load_coco
from patriot.data.people import person_boxes
from patriot.errors import PatriotError
from patriot.models.checkpoint import load_checkpoint
from patriot.models.people import detect_people
from patriot.training.engine import TrainConfig, train
from patriot.training.tasks_people import PeopleTask, match_boxes, score_ladder
from tests.egl import skip_without_egl
from tests.models.test_people import TINY_PEOPLE
from tests.models.tiny import toy_dataset

SCENARIO = "src/patriot/synth/scenarios/validation/val_crew_tow_bow.json"


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    return load_coco(toy_dataset(tmp_path_factory.mktemp("toy") / "ds"))


def config(**changes) -> TrainConfig:
    values = dict(epochs=2, batch_size=2, lr=1e-3, warmup_steps=2, validate=False, progress=False)
    values.update(changes)
    return TrainConfig(**values)


def same_weights(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_resume_across_an_epoch_boundary_is_exact(toy, tmp_path):
    """5 steps (an epoch has 3) == 2 steps + resume + 3 steps, weights bit for bit (data order,
    window draws, augmentation, optimizer, scheduler)."""
    task = PeopleTask(toy, config=TINY_PEOPLE, seed=3)
    straight = train(task, config(max_steps=5), tmp_path / "straight.pt")
    train(task, config(max_steps=2), tmp_path / "resumed.pt")
    resumed = train(task, config(max_steps=5), tmp_path / "resumed.pt", resume=True)
    assert straight.training["step"] == resumed.training["step"] == 5
    assert same_weights(straight.state_dict, resumed.state_dict)
    assert not same_weights(
        straight.state_dict, train(task, config(max_steps=4), tmp_path / "b.pt").state_dict
    )


def test_train_verb_errors_name_the_problem_before_any_work(toy, tmp_path, capsys):
    no_people = tmp_path / "no-people"
    no_people.mkdir()
    coco = json.loads((toy.root / "annotations.json").read_text())
    person = next(c["id"] for c in coco["categories"] if c["name"] == "person")
    coco["annotations"] = [a for a in coco["annotations"] if a["category_id"] != person]
    (no_people / "annotations.json").write_text(json.dumps(coco))
    out = tmp_path / "p.pt"
    cases = [
        (["--data", str(tmp_path / "missing")], "not a dataset directory"),
        (["--data", str(no_people)], "no person boxes to train the people detector on"),
        (["--data", str(toy.root), "--crop", "50"], "--crop 50: bottom-up and people models only"),
        (["--data", str(toy.root), "--input-size", "100"], "--input-size 100: must be a multiple of 32"),
    ]
    for extra, message in cases:
        assert main(["train", "people", "--out", str(out), "--no-progress", *extra]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, err
        assert not out.exists() and not (tmp_path / "p.pt.log.jsonl").exists()


def test_validation_picks_the_score_of_the_best_f1():
    """Two frames, three people; detections at 0.9 (two right), 0.4 (the third, right) and
    0.2 (three wrong): F1 is 1 from the ladder's first score above 0.2 (0.25) to 0.4, and the
    lowest of those is chosen."""
    truth = [np.array([[0, 0, 5, 20], [40, 0, 45, 20.0]]), np.array([[10, 10, 16, 30.0]])]
    found = [
        (np.array([[0, 0, 5, 20], [40, 0, 45, 20], [80, 80, 85, 100.0]]), np.array([0.9, 0.9, 0.2])),
        (np.array([[10, 10, 16, 30], [60, 0, 64, 9], [70, 0, 74, 9.0]]), np.array([0.4, 0.2, 0.2])),
    ]
    ladder = score_ladder(truth, found)
    assert ladder["best_f1"] == 1.0 and ladder["best_f1_score"] == 0.25
    at = {row["score"]: row for row in ladder["ladder"]}
    assert at[0.1]["recall"] == 1.0 and at[0.1]["false_per_frame"] == 1.5
    assert at[0.5]["recall"] == pytest.approx(2 / 3, abs=1e-4) and at[0.5]["false_per_frame"] == 0.0
    task_config = PeopleTask.final_config(None, TINY_PEOPLE, {"best_f1_score": 0.3})
    assert task_config == dataclasses.replace(TINY_PEOPLE, score_threshold=0.3)


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    out = tmp_path_factory.mktemp("render") / "crew"
    skip_without_egl()
    argv = ["render", SCENARIO, "--out", str(out), "--scale", "0.5", "--max-frames", "1"]
    assert main([*argv, "--cameras", "pano_1", "--quiet"]) == 0
    return load_coco(out)


def test_a_tiny_network_trained_on_a_rendered_frame_finds_its_people(rendered, tmp_path):
    """Trained on windows of one rendered 960×540 frame (two crew 19–21 px tall), the network
    finds both at IoU ≥ 0.3 with the renderer's truth boxes: the targets, the window geometry and
    the decoding agree with the renderer's pixels."""
    truth = person_boxes(rendered, 1)
    assert len(truth) == 2 and (truth[:, 3] - truth[:, 1]).min() > 15
    people_config = dataclasses.replace(TINY_PEOPLE, input_width=960)
    task = PeopleTask(rendered, config=people_config, seed=0)
    run = config(epochs=200, batch_size=1, lr=5e-3, warmup_steps=10)
    checkpoint = train(task, run, tmp_path / "people.pt")
    model = task.build_model()
    model.load_state_dict(checkpoint.state_dict)
    found = detect_people(model, people_config, {"pano_1": rendered.read_image(1)}, score_threshold=0.2)
    boxes = found["pano_1"].boxes
    assert match_boxes(truth, boxes, 0.3).all(), (truth, boxes, found["pano_1"].confidence)
    assert load_checkpoint(tmp_path / "people.pt", "people").classes == ["person"]


def test_the_task_refuses_data_without_a_person_category(toy):
    coco = dict(toy.coco)
    categories = {k: c for k, c in toy.categories.items() if c["name"] != "person"}
    stripped = dataclasses.replace(toy, coco=coco, categories=categories)
    with pytest.raises(PatriotError, match="no 'person' category"):
        PeopleTask(stripped, config=TINY_PEOPLE)


def test_new_train_options_are_one_line_errors_before_any_work(toy, tmp_path, capsys):
    from patriot.models.checkpoint import Checkpoint, save_checkpoint
    from patriot.models.people import PeopleConfig, build_people_detector

    wide = PeopleConfig(classes=("person", "tractor", "fuel_truck"))  # the verb's default sizes
    save_checkpoint(
        tmp_path / "wide.pt",
        Checkpoint(
            "people", wide.to_json(), build_people_detector(wide).state_dict(), classes=list(wide.classes)
        ),
    )
    out = tmp_path / "p.pt"
    data = ["--data", str(toy.root)]
    cases = [
        (["people", *data, "--classes", "person,bus"], "--classes: unknown class bus"),
        (["people", *data, "--classes", "tractor,person"], "person must come first"),
        (["people", *data, "--classes", "person,tractor,tractor"], "a class named twice"),
        (["people", *data, "--classes", "person,,tractor"], "an empty class name"),
        (
            ["people", *data, "--classes", "person,fuel_truck"],
            "no fuel_truck boxes to train the people detector on",
        ),
        (
            ["people", "--data", str(toy.root), str(tmp_path / "nowhere")],
            str(tmp_path / "nowhere") + ": not a dataset directory",
        ),
        (["hrnet", *data, "--classes", "person,tractor"], "--classes: people only"),
        (["detector", "--data", str(toy.root), str(toy.root)], "--data: one directory for detector"),
        (["hrnet", *data, "--val", str(toy.root), str(toy.root)], "--val: one directory for hrnet"),
        (
            ["people", *data, "--classes", "person,tractor", "--init", str(tmp_path / "wide.pt")],
            "its class fuel_truck is not among this run's classes",
        ),
    ]
    for argv, message in cases:
        assert main(["train", *argv, "--out", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err.strip()
        assert message in err and len(err.splitlines()) == 1, err
        assert not out.exists() and not (tmp_path / "p.pt.log.jsonl").exists()


def test_a_run_with_vehicle_classes_starts_from_a_people_only_detector(toy, tmp_path):
    """--init from a one-class detector into person + tractor (no step taken): every weight is the
    start's but the heatmap's output layer, whose person channel is the start's and whose tractor
    channel is the fresh network's (the focal-loss prior bias); the checkpoint names both classes."""
    start = train(PeopleTask(toy, config=TINY_PEOPLE, seed=1), config(max_steps=2), tmp_path / "one.pt")
    two = dataclasses.replace(TINY_PEOPLE, classes=("person", "tractor"))
    task = PeopleTask(toy, toy, config=two, seed=1)
    run = train(task, config(max_steps=0, init=str(tmp_path / "one.pt")), tmp_path / "two.pt")
    weights, before = run.state_dict, start.state_dict
    for key, value in before.items():
        if key.startswith("heatmap.2."):
            continue
        assert torch.equal(weights[key].float(), value.float()), key
    assert torch.equal(weights["heatmap.2.weight"][0].float(), before["heatmap.2.weight"][0].float())
    assert weights["heatmap.2.bias"][0] == before["heatmap.2.bias"][0]
    assert float(weights["heatmap.2.bias"][1]) == pytest.approx(-np.log(9.0), abs=1e-6)  # p = 0.1
    saved = load_checkpoint(tmp_path / "two.pt", "people")
    assert saved.classes == ["person", "tractor"] and saved.config["classes"] == ["person", "tractor"]
    assert len(saved.config["class_score_thresholds"]) == 2


def test_validation_sets_each_class_its_own_threshold():
    two = dataclasses.replace(TINY_PEOPLE, classes=("person", "tractor", "fuel_truck"))
    metrics = {"best_f1_score": 0.4, "classes": {"tractor": {"best_f1_score": 0.2}, "fuel_truck": {}}}
    chosen = PeopleTask.final_config(None, two, metrics)
    # a class validation has no box of keeps the person's
    assert chosen.score_threshold == 0.4 and chosen.class_score_thresholds == (0.4, 0.2, 0.4)
