"""The bottom-up training tasks: whole-frame targets follow the frame's resize and augmentation
(decoded back to the labelled keypoints), and `patriot train higherhrnet|pifpaf` writes checkpoints
the pipelines load."""

from __future__ import annotations

import inspect

import numpy as np
import pytest
import torch

from patriot.cli import main
from patriot.data.augment import Augmentation
from patriot.data.coco_dataset import flip_permutation, load_coco
from patriot.data.crops import apply_affine
from patriot.data.fields_decoder import decode_to_pixels
from patriot.data.rendered import RenderedDataset
from patriot.models.checkpoint import load_checkpoint
from patriot.models.higherhrnet import HigherHRNetConfig
from patriot.models.pifpaf import PifPafConfig
from patriot.pipelines.registry import build_pipeline
from patriot.pipelines.runner import load_images
from patriot.training.tasks_bottomup import BottomUpTask, HigherHRNetTask, PifPafTask
from tests.data.test_fields import match
from tests.models.tiny import toy_dataset

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    return load_coco(toy_dataset(tmp_path_factory.mktemp("toy") / "ds"))


@pytest.mark.parametrize("flip", [False, True])
def test_pifpaf_targets_decode_to_the_labelled_keypoints_in_the_network_frame(toy, flip):
    config = PifPafConfig(input_size=(320, 192))
    augmentation = (
        Augmentation.none()
        if not flip
        else Augmentation(flip=1.0, scale=(1.1, 1.1), rotation_deg=0.0, shift=0.0)
    )
    task = PifPafTask(toy, config=config, augmentation=augmentation)
    dataset = task.train_set
    index = next(i for i, image_id in enumerate(dataset.image_ids) if len(dataset.labels(image_id)[0]))
    sample = dataset[(0, index)]
    truth, _, _ = dataset.labels(dataset.image_ids[index])
    expected = apply_affine(sample["affine"].numpy(), truth[..., :2])
    learnt = truth[..., 2] >= 1
    if flip:  # under a mirror the left keypoint is where the right one was
        permutation = flip_permutation(toy.keypoint_names)
        expected, learnt = expected[:, permutation], learnt[:, permutation]
    inside = learnt  # a labelled keypoint just past the border still has field cells around it
    fields = task.codec.target_fields(sample["cif"].numpy()[:17], sample["caf"].numpy())
    decoded, confidence, _ = decode_to_pixels(fields, task.codec)
    assert ((confidence > 0).sum(axis=1) >= 3).any()
    for xy, conf, owner in zip(
        decoded, confidence, match(decoded, confidence, expected, inside), strict=True
    ):
        both = (conf > 0) & inside[owner]
        assert both.sum() == (conf > 0).sum()  # every decoded keypoint is a labelled one
        assert np.linalg.norm(xy[both] - expected[owner, both], axis=1).max() < 1.0


def test_train_verb_then_pipeline_for_both_bottom_up_models(toy, tmp_path):
    dataset = RenderedDataset(toy.root)
    frame_set = dataset.frames()[0]
    images = load_images(frame_set.image_paths)
    for name in ("pifpaf", "higherhrnet"):
        out, shipped = tmp_path / f"{name}.pt", tmp_path / "weights" / f"{name}.pt"
        argv = ["train", name, "--data", str(toy.root), "--out", str(out), "--epochs", "1"]
        argv += ["--batch-size", "2", "--input-size", "128", "--max-steps", "2", "--val-limit", "2"]
        argv += ["--no-progress", "--threads", "1", "--export", str(shipped)]
        if name == "pifpaf":
            argv += ["--confidence-loss", "focal"]
        assert main(argv) == 0
        checkpoint = load_checkpoint(out, name)
        if name == "pifpaf":  # the loss is recorded with the model's configuration, and the
            # instance selection's threshold is the one its validation chose
            assert checkpoint.model_config().confidence_loss == "focal"
            chosen = checkpoint.metrics["selection_min_score"]
            assert 0.0 < chosen < 1.0 and {"selection_recall", "selection_f1"} <= set(checkpoint.metrics)
            assert load_checkpoint(shipped, name).model_config().selection_min_score == chosen
        assert checkpoint.command.startswith(f"patriot train {name} --data")
        loss_option = "--confidence-loss focal" if name == "pifpaf" else "--heatmap-loss balanced"
        assert loss_option in checkpoint.command
        assert {"oks_AP", "px_median"} <= set(checkpoint.metrics)
        assert tuple(checkpoint.model_config().input_size) == (128, 64)
        assert load_checkpoint(shipped, name).training is None
        pipeline = build_pipeline(name, checkpoint=shipped, device="cpu")
        estimate = pipeline.process(frame_set, dataset.camera_by_name, images)
        assert estimate.frame == frame_set.frame and "network" in estimate.stage_seconds


def test_training_crops_are_windows_of_the_frame_with_their_targets(toy):
    """``train_crop``: the item is a crop × crop window of the resized frame; its affine takes the
    labelled keypoints to where its heatmap targets peak, and most windows hold an aircraft."""
    config = HigherHRNetConfig(classes=("fa18",), input_size=(320, 192), train_crop=96)
    task = HigherHRNetTask(toy, config=config, augmentation=Augmentation.none())
    dataset = task.train_set
    low, _ = task.codecs((96, 96))
    with_aircraft = 0
    for epoch in range(8):
        for index in range(len(dataset)):
            sample = dataset[(epoch, index)]
            assert sample["image"].shape == (3, 96, 96)
            assert sample["heatmaps_low"].shape == (17, 24, 24)
            assert sample["heatmaps_high"].shape == (17, 48, 48)
            truth, classes, _ = dataset.labels(dataset.image_ids[index])
            xy = apply_affine(sample["affine"].numpy(), truth[..., :2])
            inside = (truth[..., 2] >= 1) & (xy >= 4).all(-1) & (xy <= 91).all(-1) & (classes == 0)[:, None]
            with_aircraft += bool(inside.any())
            for n, j in zip(*np.nonzero(inside), strict=True):
                cell = np.round((xy[n, j] - (low.stride - 1) / 2) / low.stride).astype(int)
                assert sample["heatmaps_low"][j, cell[1], cell[0]] > 0.5
    assert with_aircraft >= 0.6 * 8 * len(dataset)
    again = dataset[(3, 1)]
    assert torch.equal(again["image"], dataset[(3, 1)]["image"])  # seeded by (seed, epoch, index)


def test_higherhrnet_trains_on_crops_from_a_topdown_hrnet_and_refuses_wrong_starts(toy, tmp_path, capsys):
    topdown = tmp_path / "hrnet.pt"
    common = ["--data", str(toy.root), "--epochs", "1", "--batch-size", "2", "--max-steps", "1"]
    common += ["--no-val", "--no-progress", "--threads", "1"]
    argv = ["train", "hrnet", *common, "--input-size", "64", "--out", str(topdown)]
    assert main(argv) == 0
    out = tmp_path / "hh.pt"
    argv = ["train", "higherhrnet", *common, "--input-size", "128", "--crop", "64"]
    argv += ["--init-backbone", str(topdown), "--tag-weight", "0.1", "--out", str(out)]
    assert main(argv) == 0
    checkpoint = load_checkpoint(out, "higherhrnet")
    assert checkpoint.model_config().train_crop == 64 and checkpoint.model_config().tag_weight == 0.1
    assert "--crop 64" in checkpoint.command and f"--init-backbone {topdown}" in checkpoint.command
    started = load_checkpoint(topdown, "hrnet").state_dict
    assert not torch.equal(checkpoint.state_dict["fuse.0.weight"], started["head.0.weight"])  # it trained
    capsys.readouterr()
    wrong = [  # (extra arguments, what the one-line error names)
        (["--init-backbone", str(out)], "'higherhrnet' checkpoint, not 'hrnet'"),
        (["--init-backbone", str(topdown), "--init", str(out)], "one start, not both"),
        (["--crop", "50"], "--crop 50"),
    ]
    for extra, message in wrong:
        argv = [
            "train",
            "higherhrnet",
            *common,
            "--input-size",
            "128",
            *extra,
            "--out",
            str(tmp_path / "x.pt"),
        ]
        assert main(argv) != 0
        assert message in capsys.readouterr().err
    assert (
        main(
            [
                "train",
                "higherhrnet",
                *common,
                "--backbone",
                "hrnet_w18_small_v2",
                "--out",
                str(tmp_path / "x.pt"),
            ]
        )
        != 0
    )
    assert "--backbone: pifpaf only" in capsys.readouterr().err
    assert not (tmp_path / "x.pt").exists()


def test_pifpaf_starts_from_a_topdown_hrnet_on_its_backbone_at_stride_4(toy, tmp_path, capsys):
    topdown = tmp_path / "hrnet.pt"
    common = ["--data", str(toy.root), "--epochs", "1", "--batch-size", "2", "--max-steps", "1"]
    common += ["--no-val", "--no-progress", "--threads", "1", "--input-size", "128"]
    assert main(["train", "hrnet", *common[:-2], "--input-size", "64", "--out", str(topdown)]) == 0
    out = tmp_path / "p.pt"
    assert (
        main(["train", "pifpaf", *common, "--crop", "64", "--init-backbone", str(topdown), "--out", str(out)])
        == 0
    )
    checkpoint = load_checkpoint(out, "pifpaf")
    config = checkpoint.model_config()
    assert (config.backbone, config.stride, config.head_channels) == ("hrnet_w18_small_v2", 4, None)
    assert "--backbone hrnet_w18_small_v2" in checkpoint.command
    started = load_checkpoint(topdown, "hrnet").state_dict
    assert checkpoint.state_dict["neck.0.weight"].shape == started["head.0.weight"].shape
    assert not torch.equal(checkpoint.state_dict["neck.0.weight"], started["head.0.weight"])  # it trained
    capsys.readouterr()
    argv = ["train", "pifpaf", *common, "--backbone", "shufflenet_v2_x1_0", "--init-backbone", str(topdown)]
    assert main([*argv, "--out", str(tmp_path / "s.pt")]) != 0
    assert (
        "its backbone is 'hrnet_w18_small_v2', this pifpaf's 'shufflenet_v2_x1_0'" in capsys.readouterr().err
    )
    assert not (tmp_path / "s.pt").exists()


def test_pifpaf_training_crops_have_fields_of_the_window(toy):
    task = PifPafTask(toy, config=PifPafConfig(input_size=(320, 192), train_crop=96))
    sample = task.train_set[(0, 0)]
    assert sample["image"].shape == (3, 96, 96)
    assert sample["cif"].shape[-2:] == (12, 12) and sample["caf"].shape[-2:] == (12, 12)
    assert task.codec.field_size == (40, 24)  # the whole frame's, which validation and the pipeline use


def test_the_shared_task_is_abstract_and_each_task_gives_all_its_parts():
    assert inspect.isabstract(BottomUpTask)
    assert BottomUpTask.__abstractmethods__ == {"make_codecs", "encode", "decode", "copy_topdown"}
    assert not inspect.isabstract(PifPafTask) and not inspect.isabstract(HigherHRNetTask)


def test_keypoint_networks_read_several_data_directories_as_one_set(toy, tmp_path):
    """hrnet and pifpaf take several --data (synthetic and real images in the same batches): the
    set they train on holds every directory's images, and the command records each directory."""
    twice = ["--data", str(toy.root), str(toy.root), "--epochs", "1", "--batch-size", "2"]
    twice += ["--max-steps", "1", "--no-val", "--no-progress", "--threads", "1"]
    runs = {
        "hrnet": ["--input-size", "64"],
        "pifpaf": ["--input-size", "128", "--crop", "64"],
    }
    for model, extra in runs.items():
        out = tmp_path / f"{model}.pt"
        assert main(["train", model, *twice, *extra, "--out", str(out)]) == 0
        checkpoint = load_checkpoint(out, model)
        assert checkpoint.data["train"]["images"] == 2 * len(toy.images)
        assert checkpoint.data["train"]["annotations"] == 2 * sum(len(a) for a in toy.annotations.values())
        assert f"--data {toy.root} {toy.root} " in checkpoint.command
