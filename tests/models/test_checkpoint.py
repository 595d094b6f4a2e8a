"""Checkpoints: round trip, provenance, and one-line errors for wrong, corrupt or foreign files."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from patriot.errors import PatriotError
from patriot.models.checkpoint import (
    Checkpoint,
    export_checkpoint,
    fast_layout,
    load_checkpoint,
    load_model,
    save_checkpoint,
)
from patriot.models.encdec import EncoderDecoder
from patriot.models.hrnet import HRNetConfig, HRNetKeypoints
from tests.models.tiny import TINY_DETECTOR, TINY_ENCDEC, TINY_HRNET, biased_detector

MAX_CONV_TERMS = 3 * 3 * 256  # the longest sum in TINY_HRNET's convolutions (hrnet_w18_small_v2)


def one_line(error: pytest.ExceptionInfo) -> str:
    message = str(error.value)
    assert "\n" not in message
    return message


@pytest.fixture(scope="module")
def hrnet_checkpoint(tmp_path_factory):
    torch.manual_seed(1)
    model = HRNetKeypoints(TINY_HRNET).eval()
    with torch.no_grad():  # make the BN statistics differ from the defaults
        model.train()(torch.rand(2, 3, 64, 64))
        model.eval()
    path = tmp_path_factory.mktemp("ckpt") / "hrnet.pt"
    checkpoint = Checkpoint(
        "hrnet",
        TINY_HRNET.to_json(),
        model.state_dict(),
        keypoints=[f"k{i}" for i in range(17)],
        classes=["fa18"],
        data={"train": {"path": "/data/train", "images": 3}},
        command="patriot train hrnet --data /data/train --out hrnet.pt",
        metrics={"oks_AP": np.float64(0.5), "px_median": np.float32(1.25)},
    )
    save_checkpoint(path, checkpoint)
    return path, model


def test_round_trip_gives_the_same_outputs_and_provenance(hrnet_checkpoint):
    path, model = hrnet_checkpoint
    images = torch.rand(2, 3, 64, 64)
    loaded, checkpoint = load_model(path, "hrnet")
    with torch.no_grad():
        # loading puts the weights in channels-last order (fast_layout): compare like with like
        assert torch.equal(fast_layout(copy.deepcopy(model))(images), loaded(images))
        plain, fast = model(images), loaded(images)
    # against the NCHW original only the kernels' summation order differs: each conv sums at most
    # K = 2304 products (3×3×256), each float32 sum within K·eps of its terms' magnitude, which the
    # output's range stands for; a lost or misplaced tensor moves the outputs by their own size
    summation = MAX_CONV_TERMS * torch.finfo(torch.float32).eps * plain.abs().max().item()
    torch.testing.assert_close(fast, plain, atol=summation, rtol=0)
    assert checkpoint.keypoints[3] == "k3" and checkpoint.classes == ["fa18"]
    assert checkpoint.command.startswith("patriot train hrnet")
    assert checkpoint.metrics == {"oks_AP": 0.5, "px_median": 1.25}  # NumPy scalars stored as plain numbers
    assert checkpoint.data["train"]["images"] == 3 and checkpoint.created


def test_shipping_copy_is_half_size_and_close(hrnet_checkpoint, tmp_path):
    path, model = hrnet_checkpoint
    shipped = tmp_path / "shipped.pt"
    export_checkpoint(path, shipped)
    assert shipped.stat().st_size < 0.6 * path.stat().st_size
    loaded, checkpoint = load_model(shipped, "hrnet")
    assert checkpoint.training is None
    images = torch.rand(1, 3, 64, 64)
    rounded = copy.deepcopy(model)  # the reference: every float tensor rounded to float16 by torch
    rounded.load_state_dict(
        {k: v.half().float() if v.is_floating_point() else v for k, v in model.state_dict().items()}
    )
    with torch.no_grad():
        shipped, original = loaded(images), model(images)
        # the same weights in the same layout run the same kernels: bit for bit
        assert torch.equal(shipped, fast_layout(rounded)(images))
    # float16 moves each weight by up to 2^-11 relative; over the network's 146 convs those
    # independent roundings add roughly in quadrature, √146 · 2^-11 ≈ 0.6 % of the output's range
    torch.testing.assert_close(shipped, original, atol=0.02 * original.abs().max().item(), rtol=0)


def test_detector_checkpoint_loaded_as_hrnet_is_a_one_line_error(tmp_path):
    path = tmp_path / "detector.pt"
    save_checkpoint(path, Checkpoint("detector", TINY_DETECTOR.to_json(), biased_detector().state_dict()))
    assert load_model(path, "detector")[1].model_config() == TINY_DETECTOR
    with pytest.raises(PatriotError) as error:
        load_model(path, "hrnet")
    message = one_line(error)
    assert "'detector' checkpoint, not 'hrnet'" in message and str(path) in message


def test_weights_that_do_not_fit_the_config_are_a_one_line_error(tmp_path):
    path = tmp_path / "encdec.pt"
    other = EncoderDecoder(TINY_ENCDEC).state_dict()
    config = HRNetConfig(num_keypoints=5, input_size=(64, 64))
    save_checkpoint(path, Checkpoint("hrnet", config.to_json(), HRNetKeypoints(TINY_HRNET).state_dict()))
    with pytest.raises(PatriotError) as error:
        load_model(path, "hrnet")
    assert "weights do not fit" in one_line(error)
    save_checkpoint(path, Checkpoint("hrnet", TINY_HRNET.to_json(), other))
    with pytest.raises(PatriotError, match="weights do not fit"):
        load_model(path, "hrnet")


def test_truncated_corrupt_and_foreign_files(hrnet_checkpoint, tmp_path):
    path, _ = hrnet_checkpoint
    data = path.read_bytes()
    truncated = tmp_path / "truncated.pt"
    truncated.write_bytes(data[: len(data) // 2])
    with pytest.raises(PatriotError) as error:
        load_checkpoint(truncated)
    assert "truncated or corrupt" in one_line(error)
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    with pytest.raises(PatriotError, match="truncated or corrupt"):
        load_checkpoint(garbage)
    foreign = tmp_path / "foreign.pt"
    torch.save({"state_dict": {}}, foreign)
    with pytest.raises(PatriotError, match="not a patriot checkpoint"):
        load_checkpoint(foreign)
    with pytest.raises(PatriotError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")


def test_loading_runs_no_pickled_code(tmp_path):
    """weights_only=True: a checkpoint holding an arbitrary object is refused, not executed."""
    path = tmp_path / "evil.pt"
    torch.save({"format": "patriot-checkpoint/1", "model_name": "hrnet", "config": Exploit()}, path)
    with pytest.raises(PatriotError, match="truncated or corrupt"):
        load_checkpoint(path)


class Exploit:
    def __reduce__(self):
        return (print, ("this must never run",))
