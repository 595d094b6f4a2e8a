"""benchmarks/detector_input_size.py: the detector built at a chosen input size sees a frame at that
size (torchvision's own transform is the reference), the choice is the highest aircraft AP, and the
written copy differs from its source in the input size and the history alone."""

from __future__ import annotations

import dataclasses
import importlib.util
import sys
from pathlib import Path

import pytest
import torch

from patriot.models import build_model
from patriot.models.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from tests.models.tiny import TINY_DETECTOR, biased_detector

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def bench():
    sys.path.insert(0, str(ROOT / "benchmarks"))  # it imports people_tiles as the benchmarks do
    path = ROOT / "benchmarks" / "detector_input_size.py"
    spec = importlib.util.spec_from_file_location("detector_input_size", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["detector_input_size"] = module  # dataclasses look their module up by name
    spec.loader.exec_module(module)
    return module


def row(bench, max_size: int, ap: float, grouped: bool = False):
    return bench.SizeRow(max_size, round(max_size * 9 / 16), grouped, ap, ap, ap, {}, 0.5, 0.8, 1.0, 0.1)


def test_a_sized_detector_takes_a_1080p_frame_at_the_chosen_size(bench):
    config = bench.sized(TINY_DETECTOR, 640)
    assert (config.min_size, config.max_size) == (360, 640)
    model = build_model("detector", config).eval()
    frame = torch.zeros(3, 1080, 1920)
    images, _ = model.transform([frame])
    assert images.image_sizes == [(360, 640)]  # torchvision's resize, 1/3 of the frame


def test_the_choice_is_the_highest_aircraft_ap_and_the_smaller_size_on_a_tie(bench):
    assert bench.choose([row(bench, 512, 0.14), row(bench, 640, 0.18), row(bench, 768, 0.17)]).max_size == 640
    assert bench.choose([row(bench, 768, 0.2), row(bench, 640, 0.2)]).max_size == 640


def test_grouped_rows_do_not_enter_the_size_choice(bench):
    rows = [row(bench, 512, 0.14), row(bench, 640, 0.12), row(bench, 640, 0.3, grouped=True)]
    assert bench.choose(rows) is rows[0]


def test_the_written_copy_changes_the_input_size_and_the_history_only(bench, tmp_path):
    source = tmp_path / "detector.pt"
    model = biased_detector()
    checkpoint = Checkpoint(
        "detector", TINY_DETECTOR.to_json(), model.state_dict(), classes=list(TINY_DETECTOR.class_names)
    )
    checkpoint = dataclasses.replace(checkpoint, history=[{"epoch": 0}], command="patriot train detector ...")
    save_checkpoint(source, checkpoint, half=True)
    rows = [row(bench, 224, 0.1), row(bench, 320, 0.3)]
    written = tmp_path / "sized.pt"
    bench.write_sized(source, bench.choose(rows), rows, tmp_path / "val", written)

    before, after = load_checkpoint(source, "detector"), load_checkpoint(written, "detector")
    assert (after.config["min_size"], after.config["max_size"]) == (180, 320)
    assert {k: v for k, v in after.config.items() if not k.endswith("_size")} == {
        k: v for k, v in before.config.items() if not k.endswith("_size")
    }
    assert after.config["anchor_sizes"] == before.config["anchor_sizes"]
    assert after.state_dict.keys() == before.state_dict.keys()
    for name, tensor in before.state_dict.items():
        assert torch.equal(after.state_dict[name], tensor), name  # float16 both: bit for bit
    assert after.command == before.command
    assert after.history[:-1] == before.history
    assert after.history[-1]["max_size"] == 320
    assert after.history[-1]["ap_aircraft_by_max_size"] == {"224": 0.1, "320": 0.3}
