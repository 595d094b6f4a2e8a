"""Repeat-factor sampling: the LVIS factors on a hand-made COCO file, the per-epoch stochastic
rounding, determinism per seed, an exact resume, the checkpoint it writes, the verb's errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from patriot.cli import main
from patriot.data.augment import sample_rng
from patriot.data.coco_dataset import DetectionDataset, load_coco
from patriot.errors import PatriotError
from patriot.models.checkpoint import export_checkpoint, load_checkpoint, save_checkpoint
from patriot.training.engine import TrainConfig, epoch_batches, epoch_keys, train
from patriot.training.repeat_factor import epoch_repeats, epoch_samples, repeat_factors
from patriot.training.tasks import DetectorTask
from tests.models.tiny import TINY_DETECTOR
from tests.training.helpers import same_weights, short_config

# a COCO file of 5 images: fa18 in 4 of them, e2 in 2, mh60 in 1, image 5 with no box
IMAGE_CLASSES = {1: ["fa18"], 2: ["fa18", "e2"], 3: ["fa18", "fa18"], 4: ["fa18", "e2", "mh60"], 5: []}
CATEGORY_IDS = {"fa18": 1, "e2": 2, "mh60": 3, "person": 4}


def write_tiny_coco(root) -> None:
    root.mkdir()
    images = [{"id": i, "file_name": f"{i}.png", "width": 64, "height": 36} for i in IMAGE_CLASSES]
    annotations = [
        {"id": 10 * i + k, "image_id": i, "category_id": CATEGORY_IDS[name], "bbox": [1, 1, 9, 9]}
        for i, names in IMAGE_CLASSES.items()
        for k, name in enumerate(names)
    ]
    categories = [{"id": k, "name": name} for name, k in CATEGORY_IDS.items()]
    coco = {"images": images, "annotations": annotations, "categories": categories}
    (root / "annotations.json").write_text(json.dumps(coco))


@pytest.fixture
def tiny_coco(tmp_path):
    write_tiny_coco(tmp_path / "coco")
    return load_coco(tmp_path / "coco")


def test_factors_follow_the_lvis_formula(tiny_coco):
    """f = 4/5, 2/5, 1/5 (a class counts once an image, however many boxes); t = 0.6:
    fa18 max(1, sqrt(0.75)) = 1, e2 sqrt(1.5), mh60 sqrt(3); each image takes its rarest class's."""
    categories = DetectionDataset(tiny_coco, ["fa18", "e2", "mh60", "person"]).image_categories()
    assert categories == [{"fa18"}, {"fa18", "e2"}, {"fa18"}, {"fa18", "e2", "mh60"}, set()]
    balance = repeat_factors(categories, 0.6)
    assert balance.category_fraction == pytest.approx({"fa18": 0.8, "e2": 0.4, "mh60": 0.2})
    expected = [1.0, math.sqrt(1.5), 1.0, math.sqrt(3.0), 1.0]
    assert balance.factors == pytest.approx(expected, rel=1e-12)  # the same arithmetic, to rounding
    assert balance.summary()["expected_per_epoch"] == pytest.approx(sum(expected), abs=0.005)


def test_classes_the_detector_does_not_train_are_not_counted(tiny_coco):
    categories = DetectionDataset(tiny_coco, ["fa18", "mh60"]).image_categories()
    assert categories == [{"fa18"}, {"fa18"}, {"fa18"}, {"fa18", "mh60"}, set()]


def test_threshold_outside_zero_to_one_is_refused():
    for threshold in (0.0, -0.1, 1.5):
        with pytest.raises(PatriotError, match="a fraction of images"):
            repeat_factors([{"fa18"}], threshold)


def test_stochastic_rounding_keeps_the_mean_and_only_floor_or_ceil():
    """Over 4000 epochs each count is floor(r) or floor(r) + 1 and averages r: the standard error of
    the mean of a Bernoulli(p) over 4000 draws is ≤ 0.008, so 0.03 is beyond 3.5 of them."""
    factors = np.array([1.0, 1.3, 2.5, 1.9])
    counts = np.stack([epoch_repeats(factors, seed=7, epoch=e) for e in range(4000)])
    assert set(np.unique(counts[:, 0])) == {1}
    assert set(np.unique(counts[:, 1])) == {1, 2} and set(np.unique(counts[:, 2])) == {2, 3}
    assert counts.mean(axis=0) == pytest.approx(factors, abs=0.03)


def test_epoch_samples_are_a_function_of_seed_and_epoch():
    factors = np.array([1.0, 1.7, 2.2, 1.0, 1.5, 3.0])
    first = epoch_samples(factors, seed=3, epoch=2)
    assert first == epoch_samples(factors, seed=3, epoch=2)
    assert first != epoch_samples(factors, seed=3, epoch=3)
    assert first != epoch_samples(factors, seed=4, epoch=2)
    repeats = epoch_repeats(factors, seed=3, epoch=2)
    for index, count in enumerate(repeats.tolist()):  # every copy once, numbered 0 … count − 1
        assert sorted(c for i, c in first if i == index) == list(range(count))


def test_off_it_is_the_plain_epoch_and_copy_zero_the_plain_augmentation():
    assert epoch_keys(10, 3, 5, 1) == [[(1, i) for i in b] for b in epoch_batches(10, 3, 5, 1)]
    plain = np.random.default_rng([3, 0, 7]).random(4)
    assert np.array_equal(sample_rng(3, 0, 7, 0).random(4), plain)
    assert not np.array_equal(sample_rng(3, 0, 7, 1).random(4), plain)


def config(**changes) -> TrainConfig:
    """The short training config, with repeat factors at threshold 1.0 unless ``changes`` say."""
    return short_config(**{"repeat_factor": 1.0, **changes})


def test_detector_resume_with_repeat_factors_is_exact(toy, tmp_path):
    """The toy set's people are in half its images: t = 1 shows those sqrt(2) times. 5 steps ==
    2 + resume + 3, across the epoch boundary, weights bit for bit; the log and checkpoint record
    the threshold and factors, and the shipping copy loads as any detector does."""
    task = DetectorTask(toy, config=TINY_DETECTOR, seed=0)
    balance = repeat_factors(task.image_categories(), 1.0)
    assert balance.factors.max() == pytest.approx(math.sqrt(2))
    shown = [int(epoch_repeats(balance.factors, 0, e).sum()) for e in (0, 1)]
    assert max(shown) > len(task.train_set)  # an image repeats in the steps trained below
    assert sum(len(epoch_keys(len(task.train_set), 2, 0, e, balance.factors)) for e in (0, 1)) >= 5
    straight = train(task, config(max_steps=5), tmp_path / "straight.pt")
    train(task, config(max_steps=2), tmp_path / "resumed.pt")
    resumed = train(task, config(max_steps=5), tmp_path / "resumed.pt", resume=True)
    assert straight.training["step"] == resumed.training["step"] == 5
    assert same_weights(straight.state_dict, resumed.state_dict)
    plain = train(task, config(max_steps=5, repeat_factor=None), tmp_path / "plain.pt")
    assert not same_weights(plain.state_dict, straight.state_dict)  # the samples did change
    log = [json.loads(line) for line in (tmp_path / "resumed.pt.log.jsonl").read_text().splitlines()]
    start = log[0]
    assert start["config"]["repeat_factor"] == 1.0
    assert start["repeat_factors"]["category_factor"]["person"] == pytest.approx(math.sqrt(2), abs=1e-4)
    saved = load_checkpoint(tmp_path / "resumed.pt", "detector")
    assert saved.training["config"]["repeat_factor"] == 1.0
    export_checkpoint(tmp_path / "resumed.pt", tmp_path / "shipped.pt")
    shipped = load_checkpoint(tmp_path / "shipped.pt", "detector")
    assert shipped.model_config() == TINY_DETECTOR and shipped.training is None
    with pytest.raises(PatriotError, match=r"--resume with repeat_factor=0\.5, but it was trained with 1\.0"):
        train(task, config(max_steps=6, repeat_factor=0.5), tmp_path / "resumed.pt", resume=True)


def test_init_from_a_detector_saved_before_a_config_field_existed(toy, tmp_path):
    """Start weights whose config lacks a field added since (grouped_classes) still start a run:
    the field takes its default, as it does when those weights are loaded anywhere else."""
    task = DetectorTask(toy, config=TINY_DETECTOR, seed=0)
    first = train(task, config(max_steps=1, repeat_factor=None), tmp_path / "first.pt")
    older = load_checkpoint(tmp_path / "first.pt", "detector")
    older.config = {k: v for k, v in older.config.items() if k != "grouped_classes"}
    save_checkpoint(tmp_path / "older.pt", older)
    second = train(task, config(max_steps=1, init=str(tmp_path / "older.pt")), tmp_path / "second.pt")
    assert second.training["step"] == 1 and not same_weights(first.state_dict, second.state_dict)


@pytest.mark.parametrize(
    ("model", "value", "message"),
    [
        ("hrnet", "0.5", "--repeat-factor: detector only"),
        ("detector", "1.5", "--repeat-factor 1.5: a fraction of images"),
    ],
)
def test_train_verb_refuses_repeat_factor_misuse(toy, tmp_path, capsys, model, value, message):
    argv = ["train", model, "--data", str(toy.root), "--out", str(tmp_path / "m.pt")]
    assert main([*argv, "--repeat-factor", value, "--no-progress", "--threads", "1"]) != 0
    assert message in capsys.readouterr().err
    assert not (tmp_path / "m.pt").exists()
