"""ONNX export of each network (tiny, untrained: tests/models/tiny.py, tests/models/bottomup_tiny.py)
round-trips against torch within the export check's limits, carries its metadata, and a model
whose metadata does not match is refused with a one-line error.

Why those limits suffice: fp32 ONNX Runtime and fp32 torch run the same arithmetic in another
order, ~1e-5 px apart on a keypoint and ~1e-4 px on a box; the keypoint solver's inputs are only
good to ~0.5 px, so 0.05 px (and a box's 0.5 px, which only places the crop) cannot move a pose."""

from __future__ import annotations

import numpy as np
import onnx
import pytest
import torch

from patriot.cli import main
from patriot.data.rendered import RenderedDataset
from patriot.errors import PatriotError
from patriot.models.checkpoint import load_checkpoint
from patriot.pipelines.runner import load_images
from patriot.runtime import export
from patriot.runtime.metadata import FORMAT, file_sha256
from patriot.runtime.session import OnnxModel
from tests.models.bottomup_tiny import write_tiny_bottomup_weights
from tests.models.tiny import toy_dataset, write_tiny_weights
from tests.pipelines.test_people_stage import tiny_people_weights

torch.set_num_threads(1)
NETWORKS = ("detector", "hrnet", "encdec", "higherhrnet", "pifpaf", "people")


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    directory = write_tiny_weights(tmp_path_factory.mktemp("weights"))
    tiny_people_weights(directory / "people.pt")
    return write_tiny_bottomup_weights(directory)


@pytest.fixture(scope="module")
def frame(tmp_path_factory):
    """One toy time step: camera images and aircraft boxes [x0, y0, x1, y1]."""
    frame_set = RenderedDataset(toy_dataset(tmp_path_factory.mktemp("clip") / "ds", frames=1)).frames()[0]
    images = load_images(frame_set.image_paths)
    boxes = [(k.camera, np.concatenate([k.bbox[:2], k.bbox[:2] + k.bbox[2:]])) for k in frame_set.keypoints]
    return images, boxes


@pytest.fixture(scope="module")
def exported(weights, frame, tmp_path_factory):
    """Each network exported once: name → (ExportResult, checkpoint path)."""
    out = tmp_path_factory.mktemp("onnx")
    results = {}
    for name in NETWORKS:
        path = weights / f"{name}.pt"
        inputs, scale = export.check_inputs(name, load_checkpoint(path).model_config(), *frame)
        results[name] = (
            export.export_network(name, path, out / f"{name}.onnx", inputs, box_scale=scale),
            path,
        )
    return results


@pytest.mark.parametrize("name", NETWORKS)
def test_export_round_trips_within_the_limits_and_carries_its_metadata(exported, name):
    result, checkpoint = exported[name]
    if name == "detector":
        assert result.box_error_px <= export.BOX_TOLERANCE_PX
        assert result.metadata.batch == 2  # the toy clip's two cameras
    else:
        assert result.relative_error <= export.RELATIVE_TOLERANCE
        assert result.metadata.batch == 0
    if name in ("hrnet", "higherhrnet"):
        assert result.keypoint_error_px <= export.KEYPOINT_TOLERANCE_PX
    props = {p.key: p.value for p in onnx.load(str(result.path)).metadata_props}
    assert props["format"] == FORMAT and props["model_name"] == name
    assert props["checkpoint_sha256"] == file_sha256(checkpoint)
    for key in ("classes", "keypoints", "input_size", "normalisation", "batch"):
        assert key in props
    model = OnnxModel(result.path, model_name=name, checkpoint_sha256=file_sha256(checkpoint))
    assert model.metadata == result.metadata
    assert model.providers[-1] == "CPUExecutionProvider"


def test_the_people_graph_takes_frames_of_another_size(exported):
    """Its frames are whole camera images of any size (multiples of 32): an export checked on one
    size runs on another and gives torch's outputs there too, to the check's relative limit."""
    from patriot.models.checkpoint import load_model

    result, checkpoint = exported["people"]
    images = np.random.default_rng(0).random((2, 3, 352, 640), dtype=np.float32)
    assert (images.shape[3], images.shape[2]) != tuple(result.metadata.input_size)
    got = OnnxModel(result.path).run(images)
    model, _ = load_model(checkpoint, "people", "cpu")
    with torch.no_grad():
        want = model.float().eval()(torch.from_numpy(images))
    for name, value in want.items():
        assert got[name].shape == tuple(value.shape) == (2, {"box": 4, "heatmap": 1}[name], 88, 160)
        scale = max(1.0, float(value.abs().max()))
        assert float(np.abs(got[name] - value.numpy()).max()) / scale <= export.RELATIVE_TOLERANCE


def test_a_model_whose_metadata_does_not_match_is_refused_in_one_line(exported):
    result, _ = exported["hrnet"]
    with pytest.raises(PatriotError, match="model_name is 'hrnet', the pipeline needs 'encdec'") as error:
        OnnxModel(result.path, model_name="encdec")
    assert "\n" not in str(error.value)
    with pytest.raises(PatriotError, match="checkpoint_sha256"):
        OnnxModel(result.path, checkpoint_sha256="0" * 64)


def test_an_onnx_file_without_patriot_metadata_is_refused(exported, tmp_path):
    proto = onnx.load(str(exported["encdec"][0].path))
    del proto.metadata_props[:]
    bare = tmp_path / "bare.onnx"
    onnx.save(proto, str(bare))
    with pytest.raises(PatriotError, match="not a patriot ONNX model"):
        OnnxModel(bare)
    (tmp_path / "junk.onnx").write_bytes(b"not onnx")
    with pytest.raises(PatriotError, match="not a loadable ONNX model"):
        OnnxModel(tmp_path / "junk.onnx")


def test_a_failed_check_is_an_error_and_writes_no_file(weights, frame, tmp_path, monkeypatch):
    path = weights / "hrnet.pt"
    inputs, _ = export.check_inputs("hrnet", load_checkpoint(path).model_config(), *frame)
    run = export._run_bytes
    monkeypatch.setattr(export, "_run_bytes", lambda data, images: [v + 0.5 for v in run(data, images)])
    with pytest.raises(PatriotError, match=r"from torch's.*no file written"):
        export.export_network("hrnet", path, tmp_path / "hrnet.onnx", inputs)
    assert not (tmp_path / "hrnet.onnx").exists()


def test_a_heatmap_peak_moved_past_the_keypoint_limit_fails_the_check():
    heatmaps = np.zeros((1, 1, 16, 16), dtype=np.float32)
    y, x = np.mgrid[:16, :16]
    heatmaps[0, 0] = np.exp(-((x - 7.0) ** 2 + (y - 8.0) ** 2) / 8.0)
    moved = np.zeros_like(heatmaps)
    moved[0, 0] = np.exp(-((x - 7.05) ** 2 + (y - 8.0) ** 2) / 8.0)  # 0.05 cell = 0.2 px at stride 4
    with pytest.raises(PatriotError, match=r"(differ|px) from torch's"):
        export.check_outputs(
            {"heatmaps": heatmaps},
            {"heatmaps": moved},
            "hrnet",
            score_floor=0.3,
            box_scale=1.0,
            input_size=(64, 64),
            where="test",
        )


def test_export_help_works(capsys):
    with pytest.raises(SystemExit) as exit_code:
        main(["export", "--help"])
    assert exit_code.value.code == 0
    out = capsys.readouterr().out
    assert "--checkpoint" in out and "metadata" in out


def test_export_command_writes_a_checked_model(weights, tmp_path, capsys):
    clip = toy_dataset(tmp_path / "clip", frames=1)
    out = tmp_path / "hrnet.onnx"
    code = main(
        ["export", "hrnet", "--checkpoint", str(weights / "hrnet.pt"), "--data", str(clip), "--out", str(out)]
    )
    assert code == 0 and out.is_file()
    assert "checked on" in capsys.readouterr().out
    assert main(["export", "hrnet", "--checkpoint", str(weights / "encdec.pt"), "--out", str(out)]) == 2


def test_a_detector_with_grouped_class_scores_exports_and_round_trips(weights, frame, tmp_path):
    """The grouped scores' post-processing (:func:`patriot.models.detector.grouped_postprocess`)
    is part of the graph: its export gives torch's boxes within the same limit."""
    import dataclasses

    from patriot.models.checkpoint import save_checkpoint

    saved = load_checkpoint(weights / "detector.pt")
    config = dataclasses.replace(
        saved.model_config(), grouped_classes=tuple(saved.model_config().class_names[:2])
    )
    path = tmp_path / "grouped.pt"
    save_checkpoint(path, dataclasses.replace(saved, config=config.to_json()))
    inputs, scale = export.check_inputs("detector", config, *frame)
    result = export.export_network("detector", path, tmp_path / "grouped.onnx", inputs, box_scale=scale)
    assert result.box_error_px <= export.BOX_TOLERANCE_PX
