"""The training loop: exact resume (after max_steps and after SIGTERM), the train verb, its errors."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal

import pytest
import torch

from patriot.cli import main
from patriot.errors import PatriotError
from patriot.models.checkpoint import export_checkpoint, load_checkpoint
from patriot.training.engine import epoch_batches, train
from patriot.training.tasks import DetectorTask, KeypointTask, YawTask
from tests.models.tiny import TINY_DETECTOR, TINY_ENCDEC, TINY_HRNET
from tests.training.helpers import same_weights
from tests.training.helpers import short_config as config


def test_epoch_order_is_a_function_of_seed_and_epoch():
    assert epoch_batches(10, 3, 0, 1) == epoch_batches(10, 3, 0, 1)
    assert epoch_batches(10, 3, 0, 1) != epoch_batches(10, 3, 0, 2)
    assert [len(b) for b in epoch_batches(10, 3, 0, 0)] == [3, 3, 3]
    assert epoch_batches(2, 8, 0, 0) in ([[0, 1]], [[1, 0]])


def test_detector_resume_across_an_epoch_boundary_is_exact(toy, tmp_path):
    """4 steps (the epoch has 3) == 2 steps + resume + 2 steps, weights bit for bit: the data order,
    augmentation, optimizer, scheduler and the RPN/ROI samplers' torch RNG all carry over."""
    task = DetectorTask(toy, config=TINY_DETECTOR, seed=0)
    assert len(epoch_batches(len(task.train_set), 2, 0, 0)) == 3
    straight = train(task, config(max_steps=4), tmp_path / "straight.pt")
    train(task, config(max_steps=2), tmp_path / "resumed.pt")
    resumed = train(task, config(max_steps=4), tmp_path / "resumed.pt", resume=True)
    assert straight.training["step"] == resumed.training["step"] == 4
    assert straight.training["epoch"] == resumed.training["epoch"] == 1
    assert same_weights(straight.state_dict, resumed.state_dict)
    saved = load_checkpoint(tmp_path / "resumed.pt", "detector")
    assert same_weights(saved.state_dict, straight.state_dict)
    assert saved.classes == list(toy.class_names) and saved.data["train"]["images"] == len(toy.images)
    log = [json.loads(line) for line in (tmp_path / "resumed.pt.log.jsonl").read_text().splitlines()]
    assert [r["event"] for r in log if "event" in r] == ["start", "done", "resume", "epoch", "done"]
    assert [r["step"] for r in log if "loss" in r] == [1, 2, 3, 4]


class StopAfter:
    """A task whose loss sends this process SIGTERM at step ``at`` (as a job being stopped would be)."""

    def __init__(self, task, at: int):
        self.task, self.at, self.calls = task, at, 0
        self.name, self.train_set = task.name, task.train_set

    def __getattr__(self, name):
        return getattr(self.task, name)

    def loss(self, model, batch, device):
        self.calls += 1
        if self.calls == self.at:
            os.kill(os.getpid(), signal.SIGTERM)
        return self.task.loss(model, batch, device)


def test_sigterm_stops_with_a_checkpoint_that_resumes_exactly(toy, tmp_path):
    task = YawTask(toy, config=TINY_ENCDEC, seed=1)
    straight = train(task, config(epochs=1), tmp_path / "straight.pt")
    steps = straight.training["step"]
    stopped = train(StopAfter(task, at=2), config(epochs=1), tmp_path / "stopped.pt")
    assert stopped.training["step"] == 2 and not stopped.training["finished"]
    resumed = train(task, config(epochs=1), tmp_path / "stopped.pt", resume=True)
    assert resumed.training["step"] == steps and resumed.training["finished"]
    assert same_weights(straight.state_dict, resumed.state_dict)


def test_resume_refuses_a_changed_recipe_and_out_must_be_new(toy, tmp_path):
    task = YawTask(toy, config=TINY_ENCDEC)
    train(task, config(max_steps=1), tmp_path / "a.pt")
    with pytest.raises(PatriotError, match="exists; pass --resume"):
        train(task, config(max_steps=1), tmp_path / "a.pt")
    with pytest.raises(PatriotError, match=r"--resume with lr=0.002, but it was trained with 0.001"):
        train(task, config(max_steps=2, lr=2e-3), tmp_path / "a.pt", resume=True)


def test_train_verb_writes_checkpoint_log_metrics_and_shipping_copy(toy, tmp_path, capsys):
    out, shipped = tmp_path / "encdec.pt", tmp_path / "weights" / "encdec.pt"
    argv = [
        "train",
        "encdec",
        "--data",
        str(toy.root),
        "--out",
        str(out),
        "--epochs",
        "1",
        "--batch-size",
        "4",
    ]
    argv += [
        "--input-size",
        "64",
        "--no-progress",
        "--val-limit",
        "8",
        "--export",
        str(shipped),
        "--threads",
        "1",
    ]
    assert main(argv) == 0
    checkpoint = load_checkpoint(out, "encdec")
    assert checkpoint.command.startswith("patriot train encdec --data")
    assert "--epochs 1 --batch-size 4" in checkpoint.command
    assert {"yaw_median_deg", "yaw_within_0.5deg", "rec_mse_median"} <= set(checkpoint.metrics)
    # the validation reconstruction error becomes the confidence scale of the shipped model
    assert checkpoint.model_config().reconstruction_scale == pytest.approx(
        checkpoint.metrics["rec_mse_median"]
    )
    # and the validation's calibrated σs those of its covariances (models/encdec.calibrated_sigmas)
    assert checkpoint.model_config().reference_sigma_px == pytest.approx(
        checkpoint.metrics["sigma_reference_px"]
    )
    assert checkpoint.model_config().yaw_sigma_deg == pytest.approx(checkpoint.metrics["sigma_yaw_deg"])
    assert checkpoint.metrics["sigma_reference_px"] == pytest.approx(
        checkpoint.metrics["ref_p90_px"] / math.sqrt(-2 * math.log(0.1)), abs=1e-3
    )
    assert load_checkpoint(shipped, "encdec").training is None
    assert (tmp_path / "encdec.pt.log.jsonl").exists()
    assert main(argv) == 2
    assert capsys.readouterr().err.strip().endswith("pass --resume to continue it or remove it to start over")
    assert main([*argv, "--resume"]) == 0  # a finished run resumes to itself (rerunning a recipe)
    again = load_checkpoint(out, "encdec")
    assert again.training["step"] == checkpoint.training["step"]
    assert all(torch.equal(again.state_dict[k], v) for k, v in checkpoint.state_dict.items())


def test_init_starts_a_new_run_from_shipped_weights_and_refuses_another_model(toy, tmp_path, capsys):
    task = YawTask(toy, config=TINY_ENCDEC, seed=0)
    first = train(task, config(max_steps=2), tmp_path / "first.pt")
    shipped = tmp_path / "first-shipped.pt"
    export_checkpoint(tmp_path / "first.pt", shipped)
    # zero steps: the new run's weights are the shipped ones (float16 → float32)
    started = train(task, config(max_steps=0, init=str(shipped)), tmp_path / "second.pt")
    assert started.training["step"] == 0
    for key, value in first.state_dict.items():
        if value.is_floating_point():
            torch.testing.assert_close(started.state_dict[key], value.half().float())
    fresh = train(task, config(max_steps=0), tmp_path / "fresh.pt")
    assert not same_weights(fresh.state_dict, started.state_dict)
    with pytest.raises(PatriotError, match="not 'detector'"):
        train(
            DetectorTask(toy, config=TINY_DETECTOR), config(max_steps=1, init=str(shipped)), tmp_path / "d.pt"
        )
    wider = YawTask(toy, config=dataclasses.replace(TINY_ENCDEC, input_size=TINY_ENCDEC.input_size * 2))
    with pytest.raises(PatriotError, match="another configuration"):
        train(wider, config(max_steps=1, init=str(shipped)), tmp_path / "w.pt")


def test_init_accepts_a_calibrated_encdec_and_a_resized_hrnet(toy, tmp_path):
    """--init compares configurations less each task's ``init_may_differ``: an encdec whose export
    recorded its validation calibrations starts a default-configured run; an HRNet (fully
    convolutional) continues at another crop size; other differences still refuse."""
    task = YawTask(toy, config=TINY_ENCDEC, seed=0)
    calibrated = train(task, config(max_steps=1, validate=True, val_limit=4), tmp_path / "calibrated.pt")
    assert calibrated.model_config().reference_sigma_px != TINY_ENCDEC.reference_sigma_px
    train(task, config(max_steps=0, init=str(tmp_path / "calibrated.pt")), tmp_path / "continued.pt")

    small = KeypointTask(toy, config=TINY_HRNET, seed=0)
    train(small, config(max_steps=1), tmp_path / "hrnet.pt")
    larger = KeypointTask(toy, config=dataclasses.replace(TINY_HRNET, input_size=(96, 96)), seed=0)
    resized = train(larger, config(max_steps=0, init=str(tmp_path / "hrnet.pt")), tmp_path / "hrnet96.pt")
    assert tuple(resized.config["input_size"]) == (96, 96)
    wider = KeypointTask(toy, config=dataclasses.replace(TINY_HRNET, sigma=3.0), seed=0)
    with pytest.raises(PatriotError, match="another configuration"):
        train(wider, config(max_steps=1, init=str(tmp_path / "hrnet.pt")), tmp_path / "h.pt")


def test_detector_init_keeps_its_classes_when_the_data_lists_unused_ones(toy, tmp_path):
    """Continuing a detector on data whose COCO file lists categories it has no instance of (assets
    added after the detector was trained) keeps the detector's classes; data with instances of a
    class the detector lacks is refused, naming the class."""
    from patriot.commands.train import detector_classes

    classes = tuple(toy.class_names)
    start = DetectorTask(toy, config=dataclasses.replace(TINY_DETECTOR, class_names=classes), seed=0)
    train(start, config(max_steps=0), tmp_path / "det.pt")
    new_id = max(toy.categories) + 1
    listed = dataclasses.replace(toy, categories={**toy.categories, new_id: {"id": new_id, "name": "crane"}})
    assert detector_classes(listed, None) == (*classes, "crane")
    assert detector_classes(listed, tmp_path / "det.pt") == classes
    image = next(iter(listed.annotations))
    labelled = dataclasses.replace(
        listed,
        annotations={**listed.annotations, image: [*listed.annotations[image], {"category_id": new_id}]},
    )
    with pytest.raises(PatriotError, match="no class crane"):
        detector_classes(labelled, tmp_path / "det.pt")


def test_camera_effects_are_a_detector_probability_recorded_in_its_command(toy, tmp_path, capsys):
    from patriot.cli import build_parser
    from patriot.commands.train import canonical_command

    common = ["--data", str(toy.root), "--out", str(tmp_path / "x.pt"), "--no-progress", "--threads", "1"]
    assert main(["train", "detector", *common, "--camera-effects", "1.5"]) == 2
    assert (
        capsys.readouterr().err.strip()
        == "patriot train: error: --camera-effects 1.5: a probability, from 0 to 1"
    )
    assert main(["train", "hrnet", *common, "--camera-effects", "0.3"]) == 2
    assert "--camera-effects: detector only" in capsys.readouterr().err
    assert not (tmp_path / "x.pt").exists()

    def command(*extra: str) -> str:
        args = build_parser().parse_args(["train", "detector", *common, *extra])
        return canonical_command(args, config(), None)

    assert command("--camera-effects", "0.3").endswith("--min-size 360 --max-size 640 --camera-effects 0.3")
    assert "--camera-effects" not in command()  # the recipes of the shipped detector read as before
