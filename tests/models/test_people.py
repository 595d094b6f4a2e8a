"""The people detector: its decoder against hand-made heatmaps, its targets decoded back to the
boxes they came from, its losses, its frame geometry and its checkpoint round trip."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from patriot.data.people import MAX_PEOPLE, centre_targets, draw_gaussian, gaussian_radius
from patriot.models.checkpoint import Checkpoint, load_model, save_checkpoint
from patriot.models.people import (
    PeopleConfig,
    build_people_detector,
    decode_people,
    detect_people,
    frame_tensor,
    input_geometry,
)
from patriot.training.tasks_people import box_loss, centre_focal_loss, match_boxes

TINY_PEOPLE = PeopleConfig(input_width=256, neck_channels=16, head_channels=16, train_crop=64)
LOGIT_HIGH = math.log(0.9 / 0.1)  # sigmoid → 0.9


def logits_of(probability: np.ndarray) -> torch.Tensor:
    p = np.clip(probability, 1e-6, 1 - 1e-6)
    return torch.from_numpy(np.log(p / (1 - p))).float()


def test_decoder_reads_peaks_offsets_and_sizes_from_hand_made_maps():
    """Two peaks on a 10×12 map: cell (col 3, row 2) with p 0.9, offset (0.25, 0.75), box 8×20 px;
    cell (col 9, row 7) with p 0.6, offset (0.5, 0.5), box 4×10 px. At stride 4 the centres are
    (cell + offset)·4 − 0.5 px."""
    probability = np.full((1, 1, 10, 12), 0.01)
    probability[0, 0, 2, 3], probability[0, 0, 7, 9] = 0.9, 0.6
    box = np.zeros((1, 4, 10, 12), dtype=np.float32)
    box[0, :, 2, 3] = (math.log(8), math.log(20), 0.25, 0.75)
    box[0, :, 7, 9] = (math.log(4), math.log(10), 0.5, 0.5)
    (found,) = decode_people(logits_of(probability), torch.from_numpy(box), 4, 0.3, 10)
    centres = [(3.25 * 4 - 0.5, 2.75 * 4 - 0.5), (9.5 * 4 - 0.5, 7.5 * 4 - 0.5)]
    expected = [
        [centres[0][0] - 4, centres[0][1] - 10, centres[0][0] + 4, centres[0][1] + 10],
        [centres[1][0] - 2, centres[1][1] - 5, centres[1][0] + 2, centres[1][1] + 5],
    ]
    # float32 exp/log of sizes ≤ 20 px: ≤ 1e-5 px off
    np.testing.assert_allclose(found.boxes, expected, atol=1e-4)
    np.testing.assert_allclose(found.scores, [0.9, 0.6], atol=1e-6)


def test_decoder_keeps_only_local_maxima_above_the_threshold_best_first_up_to_the_cap():
    probability = np.full((1, 1, 8, 8), 0.01)
    probability[0, 0, 4, 4] = 0.8
    probability[0, 0, 4, 5] = 0.7  # a neighbour of a higher peak: not a maximum of its 3×3
    probability[0, 0, 0, 0] = 0.5
    probability[0, 0, 7, 2] = 0.25  # below 0.3
    probability[0, 0, 1, 7] = 0.4
    box = torch.zeros(1, 4, 8, 8)
    (found,) = decode_people(logits_of(probability), box, 4, 0.3, 10)
    np.testing.assert_allclose(found.scores, [0.8, 0.5, 0.4], atol=1e-6)
    (capped,) = decode_people(logits_of(probability), box, 4, 0.3, 2)
    np.testing.assert_allclose(capped.scores, [0.8, 0.5], atol=1e-6)
    (none,) = decode_people(logits_of(probability), box, 4, 0.95, 10)
    assert none.boxes.shape == (0, 4) and none.scores.shape == (0,)


def test_targets_decode_back_to_their_boxes():
    """Encode three boxes (input px) as CenterNet targets, write the targets into the decoder's
    maps (the heatmap as probabilities, the box values at their cells): the boxes come back."""
    boxes = np.array([[10.0, 20.0, 16.0, 41.0], [100.3, 50.2, 104.9, 60.0], [200.0, 100.0, 230.0, 160.0]])
    cells = (64, 40)
    targets = centre_targets(boxes, cells, 4, 0.7)
    heatmap = targets["heatmap"]
    assert heatmap.shape == (1, 40, 64) and heatmap.max() == 1.0 and (heatmap == 1.0).sum() == 3
    assert (
        targets["mask"].sum() == 3 and targets["mask"][3:].sum() == 0 and len(targets["mask"]) == MAX_PEOPLE
    )
    box_map = np.zeros((4, cells[1] * cells[0]), dtype=np.float32)
    for k in range(3):
        box_map[:, targets["index"][k]] = targets["box"][k]
    (found,) = decode_people(
        logits_of(heatmap[None]), torch.from_numpy(box_map.reshape(1, 4, cells[1], cells[0])), 4, 0.5, 10
    )
    order = np.argsort(found.boxes[:, 0])
    np.testing.assert_allclose(found.boxes[order], boxes, atol=1e-4)  # float32 of values < 250 px


def test_gaussian_radius_is_the_reference_codes_and_the_gaussian_peaks_on_its_cell():
    """h 5, w 2 cells, IoU 0.7, by hand: r1 = (7 + √(49 − 4·1.7647)) / 2 = 6.738,
    r2 = (14 + √(196 − 48)) / 2 = 13.08, r3 = (−9.8 + √(96.04 + 33.6)) / 2 = 0.7930: the smallest."""
    assert gaussian_radius(5.0, 2.0, 0.7) == pytest.approx(0.7930, abs=1e-4)
    assert gaussian_radius(40.0, 15.0, 0.7) > gaussian_radius(12.0, 4.0, 0.7) > gaussian_radius(5.0, 2.0, 0.7)
    heatmap = np.zeros((9, 9), dtype=np.float32)
    draw_gaussian(heatmap, (4, 4), 2)
    assert heatmap[4, 4] == 1.0 and heatmap[4, 6] == pytest.approx(math.exp(-4 / (2 * (5 / 6) ** 2)))
    assert heatmap[0, 0] == 0.0 and np.allclose(heatmap, heatmap.T) and np.allclose(heatmap, heatmap[::-1])


def test_focal_loss_is_low_for_the_target_and_box_loss_only_counts_people():
    target = torch.zeros(1, 1, 6, 6)
    target[0, 0, 2, 3] = 1.0
    right = centre_focal_loss(logits_of(np.clip(target.numpy(), 0.001, 0.999)), target)
    wrong = centre_focal_loss(torch.zeros(1, 1, 6, 6), target)
    assert right < 0.01 < wrong
    box = torch.zeros(1, 4, 6, 6)
    box[0, :, 2, 3] = torch.tensor([1.0, 2.0, 0.5, 0.5])
    index = torch.tensor([[2 * 6 + 3, 0]])
    truth = torch.tensor([[[1.0, 2.0, 0.5, 0.5], [9.0, 9.0, 9.0, 9.0]]])
    assert box_loss(box, index, truth, torch.tensor([[1.0, 0.0]])) == 0.0
    assert box_loss(box, index, truth, torch.tensor([[1.0, 1.0]])) == pytest.approx(9.0 * 4 / 8)


def test_frames_are_scaled_to_the_input_width_and_padded_to_32():
    assert input_geometry(1920, 1080, 960) == ((960, 540), (960, 544))
    assert input_geometry(960, 540, 960) == ((960, 540), (960, 544))
    image = np.zeros((1080, 1920, 3), dtype=np.uint8)
    tensor, affine = frame_tensor(image, 960)
    assert tensor.shape == (3, 544, 960) and np.allclose(tensor[:, 540:], 127 / 255)
    np.testing.assert_allclose(affine[:, :2], [[0.5, 0.0], [0.0, 0.5]])


def test_match_boxes_is_one_to_one():
    truth = np.array([[0.0, 0.0, 10.0, 20.0], [50.0, 50.0, 60.0, 70.0]])
    found = np.array([[0.5, 0.5, 10.0, 20.0], [1.0, 0.0, 11.0, 20.0]])  # both on the first person
    assert match_boxes(truth, found, 0.3).tolist() == [True, False]
    assert match_boxes(truth, np.zeros((0, 4)), 0.3).tolist() == [False, False]


def test_detect_maps_boxes_to_frame_pixels_and_the_checkpoint_round_trips(tmp_path):
    """An untrained network at score 0 (every local maximum a detection): the boxes come back in the
    frame's pixels (a frame twice the input width: every coordinate doubled) and a saved float16
    checkpoint loads into the same detections."""
    torch.manual_seed(0)
    model = build_people_detector(TINY_PEOPLE).eval()
    image = np.random.default_rng(0).integers(0, 255, (288, 512, 3), dtype=np.uint8)
    found = detect_people(model, TINY_PEOPLE, {"cam": image}, score_threshold=0.0)["cam"]
    tensor, _ = frame_tensor(image, TINY_PEOPLE.input_width)
    with torch.no_grad():
        outputs = model(torch.from_numpy(tensor)[None])
    (raw,) = decode_people(outputs["heatmap"], outputs["box"], 4, 0.0, TINY_PEOPLE.max_detections)
    assert len(found) == len(raw.boxes) > 0 and set(found.class_names) == {"person"}
    # frame px = 2 · (input px + 0.5) − 0.5 (the pixel-centre convention of resize_image)
    np.testing.assert_allclose(found.boxes, 2 * (raw.boxes + 0.5) - 0.5, atol=1e-4)
    path = tmp_path / "people.pt"
    save_checkpoint(path, Checkpoint("people", TINY_PEOPLE.to_json(), model.state_dict(), classes=["person"]))
    loaded, saved = load_model(path, "people")
    assert saved.model_config() == TINY_PEOPLE
    again = detect_people(loaded, TINY_PEOPLE, {"cam": image}, score_threshold=0.0)["cam"]
    np.testing.assert_allclose(again.boxes, found.boxes, atol=1e-3)


def test_decoder_names_the_class_of_each_peak_and_applies_each_class_its_threshold():
    """Three channels (person, tractor, fuel_truck) on a 10×12 map: a person peak at (col 3, row 2)
    p 0.9, a tractor peak at (col 8, row 6) p 0.5, a fuel-truck peak at the person's very cell
    p 0.7 (peaks are local maxima of their own channel, so both stay) and a fuel-truck peak at
    (col 11, row 9) p 0.35, under that class's threshold 0.4 but above the others' 0.3."""
    probability = np.full((1, 3, 10, 12), 0.01)
    probability[0, 0, 2, 3] = 0.9
    probability[0, 1, 6, 8] = 0.5
    probability[0, 2, 2, 3] = 0.7
    probability[0, 2, 9, 11] = 0.35
    box = np.zeros((1, 4, 10, 12), dtype=np.float32)
    box[0, :, 2, 3] = (math.log(8), math.log(20), 0.5, 0.5)
    box[0, :, 6, 8] = (math.log(16), math.log(8), 0.5, 0.5)
    (found,) = decode_people(logits_of(probability), torch.from_numpy(box), 4, (0.3, 0.3, 0.4), 10)
    np.testing.assert_allclose(found.scores, [0.9, 0.7, 0.5], atol=1e-6)
    assert found.classes.tolist() == [0, 2, 1]
    # float32 exp/log of sizes ≤ 20 px: ≤ 1e-5 px off
    np.testing.assert_allclose(
        found.boxes[2],
        [8.5 * 4 - 0.5 - 8, 6.5 * 4 - 0.5 - 4, 8.5 * 4 - 0.5 + 8, 6.5 * 4 - 0.5 + 4],
        atol=1e-4,
    )
    np.testing.assert_allclose(found.boxes[0], found.boxes[1], atol=0)  # one shared box head
    (single,) = decode_people(logits_of(probability), torch.from_numpy(box), 4, 0.3, 10)
    assert single.classes.tolist() == [0, 2, 1, 2]
    with pytest.raises(ValueError, match="2 score thresholds for 3 heatmap channels"):
        decode_people(logits_of(probability), torch.from_numpy(box), 4, (0.3, 0.3), 10)


def test_targets_of_several_classes_peak_on_their_own_channel():
    boxes = np.array([[10.0, 20.0, 16.0, 41.0], [100.0, 50.0, 140.0, 70.0]])
    targets = centre_targets(boxes, (64, 40), 4, 0.7, labels=np.array([0, 2]), num_classes=3)
    heatmap = targets["heatmap"]
    assert heatmap.shape == (3, 40, 64) and heatmap[1].max() == 0.0
    # centres (13, 30.5) and (120, 60) px → cells (3, 7) and (30, 15) at stride 4
    assert heatmap[0, 7, 3] == 1.0 and heatmap[2, 15, 30] == 1.0
    assert (heatmap[0] == 1.0).sum() == 1 and (heatmap[2] == 1.0).sum() == 1


def test_detections_carry_the_checkpoints_class_names():
    torch.manual_seed(0)
    config = dataclasses.replace(TINY_PEOPLE, classes=("person", "tractor"))
    model = build_people_detector(config)
    assert model.heatmap[-1].out_channels == 2
    with torch.no_grad():  # every cell of the tractor channel a peak candidate, none of the person's
        model.heatmap[-1].bias[:] = torch.tensor([-20.0, 20.0])
        model.heatmap[-1].weight.zero_()
    found = detect_people(model, config, {"cam": np.zeros((144, 256, 3), np.uint8)}, score_threshold=0.5)
    assert found["cam"].class_names and set(found["cam"].class_names) == {"tractor"}


def test_a_people_only_checkpoint_without_the_classes_field_loads_as_the_person_detector(tmp_path):
    """A checkpoint written before the configuration named its classes (no ``classes`` nor
    ``class_score_thresholds`` in its config) loads as a one-channel person detector."""
    torch.manual_seed(0)
    model = build_people_detector(TINY_PEOPLE)
    old_config = {
        k: v for k, v in TINY_PEOPLE.to_json().items() if k not in ("classes", "class_score_thresholds")
    }
    save_checkpoint(
        tmp_path / "old.pt", Checkpoint("people", old_config, model.state_dict(), classes=["person"])
    )
    loaded, saved = load_model(tmp_path / "old.pt", "people")
    config = saved.model_config()
    assert config.classes == ("person",) and config.thresholds() == (TINY_PEOPLE.score_threshold,)
    image = np.random.default_rng(0).integers(0, 256, (144, 256, 3), dtype=np.uint8)
    found = detect_people(loaded, config, {"cam": image}, score_threshold=0.0)["cam"]
    assert len(found) > 0 and set(found.class_names) == {"person"}


def test_the_configuration_refuses_mismatched_class_thresholds():
    with pytest.raises(ValueError, match="1 class score thresholds for 2 classes"):
        PeopleConfig(classes=("person", "tractor"), class_score_thresholds=(0.3,))
    with pytest.raises(ValueError, match="each once"):
        PeopleConfig(classes=("person", "person"))
    round_trip = PeopleConfig(classes=("person", "tractor"), class_score_thresholds=(0.4, 0.25))
    assert PeopleConfig.from_json(round_trip.to_json()) == round_trip
