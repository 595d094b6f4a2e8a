"""patriot experiment sim2real: a tiny run end to end (Cycles renders, a training step per regime,
scoring, report), resuming, the metrics file's shape, the targets' logic, the keypoint scores
against the truth itself, the true-mesh outline source, bad input and --out safety."""

from __future__ import annotations

import json

import numpy as np
import pytest

from patriot.cli import main
from patriot.evaluation.sim2real import REGIMES, clip_scenario
from patriot.evaluation.sim2real_report import targets
from patriot.evaluation.sim2real_scoring import keypoint_scores
from patriot.records import DeckPose, Keypoints, PosesRecord
from patriot.synth.blender_renderer import bpy_available

TINY = [
    "--scale",
    "0.05",
    "--real-scenes",
    "3",
    "--cameras-per-scene",
    "1",
    "--real-val-fraction",
    "0.34",
    "--test-frames",
    "2",
    "--test-cameras",
    "pano_2",
    "--networks",
    "hrnet",
    "--epochs",
    "1",
    "--scratch-epochs",
    "1",
    "--mix-scenes",
    "1",
    "--threads",
    "1",
    "--quiet",
]


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    """One tiny experiment (96×54 images, a 2-frame clip, one training step per regime)."""
    if not bpy_available():
        pytest.fail("bpy is not installed (pip install --no-deps bpy==4.5.15): the experiment needs Cycles")
    out = tmp_path_factory.mktemp("sim2real") / "exp"
    assert main(["experiment", "sim2real", "--out", str(out), *TINY]) == 0
    return out


def test_tiny_run_writes_report_metrics_and_plots(tiny_run):
    metrics = json.loads((tiny_run / "metrics.json").read_text())
    assert set(metrics["regimes"]) == {"synthetic", "real", "synthetic+real", "synthetic+real-mixed"}
    for row in metrics["regimes"].values():
        assert 0.0 <= row["oks_ap"] <= 1.0
        assert 0.0 <= row["in_spec_pct"] <= 100.0
        for clip in ("real_test", "synthetic_test"):
            poses = row["networks"]["hrnet"][clip]["poses"]
            expected = (
                {"keypoints", "outline_nominal", "outline_true"}
                if clip == "real_test"
                else {
                    "keypoints",
                    "outline_nominal",
                }
            )
            assert set(poses) == expected
    assert len(metrics["targets"]) == 4 and all(isinstance(t["met"], bool) for t in metrics["targets"])
    report = (tiny_run / "report.md").read_text()
    assert metrics["command"] in report and "| target | met |" in report
    for name in ("detections_hrnet.png", "in_spec_hrnet.png"):
        assert (tiny_run / "plots" / name).read_bytes()[:4] == b"\x89PNG"
    # the real set is Cycles with perturbed airframes; the test clips differ in renderer and airframes
    real = json.loads((tiny_run / "data" / "real" / "train" / "annotations.json").read_text())
    assert real["info"]["renderer"] == "blender-fast"
    truth = [json.loads(line) for line in (tiny_run / "data" / "real_test" / "truth.jsonl").open()]
    synthetic = [json.loads(line) for line in (tiny_run / "data" / "synthetic_test" / "truth.jsonl").open()]
    aircraft = [a for a in truth[0]["assets"] if a["class"] in ("fa18", "e2")]
    assert aircraft and all(a.get("airframe") for a in aircraft)
    assert not any(a.get("airframe") for a in synthetic[0]["assets"])
    scores = json.loads((tiny_run / "scores" / "real_test" / "hrnet-synthetic.json").read_text())
    for outcome in scores["outline"].values():  # every fused aircraft pose in one of the outcomes
        assert set(outcome) == {"refined", "scaled", "mismatch", "unrefined", "no_fit"}
        assert outcome["refined"] + outcome["mismatch"] + outcome["unrefined"] + outcome["no_fit"] > 0
        assert outcome["scaled"] <= outcome["refined"]
    # the three regimes that train are real checkpoints in DIR; synthetic is the shipped file
    assert (tiny_run / "train" / "hrnet-real.pt").is_file()
    assert (tiny_run / "train" / "hrnet-synthetic_plus_real.pt").is_file()
    assert (tiny_run / "train" / "hrnet-synthetic_plus_real-mixed.pt").is_file()
    # the mixed regime trained on the real set and the synthetic mix as one set
    log = [
        json.loads(line)
        for line in (tiny_run / "train" / "hrnet-synthetic_plus_real-mixed.pt.log.jsonl").open()
    ]
    command = log[0]["command"]
    assert str(tiny_run / "data" / "real" / "train") in command
    assert str(tiny_run / "data" / "synthetic_mix" / "train") in command
    mix = json.loads((tiny_run / "data" / "synthetic_mix" / "train" / "annotations.json").read_text())
    assert mix["info"]["renderer"] == "gl" and mix["images"]
    # each regime's training size comes from its log: the shipped weights' runs, and the runs here
    training = metrics["training"]["hrnet"]
    assert training["synthetic"]["steps"] > 1000 and training["synthetic"]["log"] == "hrnet.log.jsonl"
    for regime in ("real", "synthetic+real", "synthetic+real-mixed"):
        assert (
            training[regime]["runs"] == 1
            and training[regime]["steps"] >= 1
            and training[regime]["epochs"] == 1
        )
    assert training["real"]["init"] is None and training["synthetic+real"]["init"].endswith("hrnet.pt")
    assert "## Training" in report and "| hrnet | real | " in report


def test_a_rerun_resumes_without_redoing_any_stage(tiny_run, capsys):
    before = (tiny_run / "train" / "hrnet-real.pt").stat().st_mtime_ns
    assert main(["experiment", "sim2real", "--out", str(tiny_run), *TINY]) == 0
    err = capsys.readouterr().err
    assert "rendering the" not in err and "training hrnet" not in err and "scoring hrnet" not in err
    # real set, synthetic mix, two clips, three trainings, 4 regimes × 2 clips
    assert err.count("(done)") == 4 + 3 + 8
    assert (tiny_run / "train" / "hrnet-real.pt").stat().st_mtime_ns == before


def test_keypoint_scores_of_the_truth_itself_are_perfect(tmp_path):
    """The clip's own labels as the estimates: OKS AP 1 and one detection per labelled aircraft
    (pycocotools is the independent reference)."""
    from patriot.data.coco_dataset import load_coco
    from patriot.synth.dataset import RenderOptions, render_scenario

    out = tmp_path / "clip"
    render_scenario(clip_scenario(real=False), out, RenderOptions(0.1, ["pano_2"], 2, progress=False))
    data = load_coco(out)
    estimates: dict[int, list[Keypoints]] = {}
    for image_id, info in data.images.items():
        for ann in data.annotations[image_id]:
            name = data.categories[ann["category_id"]]["name"]
            if name not in ("fa18", "e2", "mh60"):
                continue
            triplets = np.reshape(ann["keypoints"], (-1, 3))
            estimates.setdefault(int(info["frame"]), []).append(
                Keypoints(info["camera"], name, triplets[:, :2], (triplets[:, 2] > 0).astype(float))
            )
    scores = keypoint_scores(out, estimates)
    assert scores["oks_ap"] == pytest.approx(1.0)
    assert scores["detections"] == [
        len(data.annotations[i])
        - sum(
            1
            for a in data.annotations[i]
            if data.categories[a["category_id"]]["name"] not in ("fa18", "e2", "mh60")
        )
        for i in sorted(data.images)
    ]
    assert all(c == 1.0 for c in scores["confidences"])


def _coco_oks(truth: np.ndarray, estimate: np.ndarray, area: float, sigmas: np.ndarray) -> float:
    """COCO's object keypoint similarity, written out from its definition
    (cocodataset.org/#keypoints-eval): the mean over the labelled keypoints (v > 0) of
    exp(-d² / (2 s² κ²)), s² the object's area, κ = 2σ."""
    labelled = truth[:, 2] > 0
    d2 = ((truth[:, :2] - estimate) ** 2).sum(axis=1)
    return float(np.exp(-d2 / (2 * area * (2 * sigmas) ** 2))[labelled].mean())


def test_keypoint_scores_follow_the_oks_definition_for_offset_and_incomplete_sets(tmp_path):
    """Keypoint sets made from the clip's labels, each moved sideways by the offset that puts its
    OKS at 0.57 (the definition, solved with SciPy's brentq): OKS AP 0.2 (matched at the 0.50 and
    0.55 thresholds only), every aircraft's best OKS 0.57. Then unmoved sets lacking three
    labelled keypoints each, as a bottom-up network's do (confidence 0): a lacking keypoint counts
    as a miss, so each best OKS is the definition's with those keypoints at (0, 0)."""
    from scipy.optimize import brentq

    from patriot.assets import load_aircraft
    from patriot.data.coco_dataset import load_coco
    from patriot.synth.dataset import RenderOptions, render_scenario

    out = tmp_path / "clip"
    render_scenario(clip_scenario(real=False), out, RenderOptions(0.2, ["pano_2"], 2, progress=False))
    data = load_coco(out)
    sigmas = np.asarray(load_aircraft("fa18").sigmas)
    aircraft = ("fa18", "e2", "mh60")
    labels = [
        (info, ann, np.reshape(ann["keypoints"], (-1, 3)).astype(float))
        for image_id, info in sorted(data.images.items())
        for ann in data.annotations[image_id]
        if data.categories[ann["category_id"]]["name"] in aircraft
    ]
    assert sum(1 for *_, t in labels if (t[:, 2] == 2).sum() >= 6) >= 3

    def scored(make):
        estimates: dict[int, list[Keypoints]] = {}
        for info, ann, truth in labels:
            xy, confidence = make(ann, truth)
            name = data.categories[ann["category_id"]]["name"]
            estimates.setdefault(int(info["frame"]), []).append(
                Keypoints(info["camera"], name, xy, confidence)
            )
        return keypoint_scores(out, estimates)

    def shifted(ann, truth):
        def oks_at(dx):
            return _coco_oks(truth, truth[:, :2] + [dx, 0.0], ann["area"], sigmas) - 0.57

        dx = brentq(oks_at, 0.0, 1e3)
        return truth[:, :2] + [dx, 0.0], np.ones(len(truth))

    scores = scored(shifted)
    assert scores["oks_ap50"] == pytest.approx(1.0) and scores["oks_ap"] == pytest.approx(0.2)
    # 1e-3: brentq's root to its default xtol, and pycocotools' eps in the area
    np.testing.assert_allclose(scores["oks_best"], 0.57, atol=1e-3)
    assert scores["oks_median"] == pytest.approx(0.57, abs=1e-3)

    lacking = {}

    def incomplete(ann, truth):
        confidence = (truth[:, 2] > 0).astype(float)
        confidence[np.flatnonzero(truth[:, 2] > 0)[:3]] = 0.0
        xy = np.where(confidence[:, None] > 0, truth[:, :2], 0.0)
        lacking[ann["id"]] = _coco_oks(truth, xy, ann["area"], sigmas)
        return xy, confidence

    scores = scored(incomplete)
    expected = [lacking[ann["id"]] for _, ann, t in labels if (t[:, 2] == 2).sum() >= 6]
    np.testing.assert_allclose(scores["oks_best"], expected, atol=1e-4)  # best_oks rounds to 4 decimals
    assert max(expected) < 0.95  # three keypoints of ≤ 17 missed


def _scores(ap: dict[str, float], spec_real: dict[str, float], spec_synth: dict[str, float]) -> dict:
    def record(ap_value, spec, yaw):
        row = {"in_spec_pct": spec, "angle_median_deg": yaw}
        return {
            "keypoints": {"oks_ap": ap_value},
            "poses": {"keypoints": {**row, "angle_median_deg": yaw + 1}, "outline_nominal": row},
        }

    return {
        "real_test": {"hrnet": {r: record(ap[r], spec_real[r], 0.5) for r in REGIMES}},
        "synthetic_test": {"hrnet": {r: record(ap[r], spec_synth[r], 0.5) for r in REGIMES}},
    }


def test_targets_are_met_only_when_the_numbers_say_so():
    # the mixed regime beats every other, but the targets compare synthetic+real with the other two
    mixed = "synthetic+real-mixed"
    ap = {"synthetic": 0.5, "real": 0.3, "synthetic+real": 0.6, mixed: 0.9}
    good = targets(
        _scores(
            ap,
            {"synthetic": 50, "real": 20, "synthetic+real": 70, mixed: 95},
            {"synthetic": 58, "real": 10, "synthetic+real": 72, mixed: 96},
        ),
        ("hrnet",),
    )
    assert [t["met"] for t in good] == [True, True, True, True]
    assert mixed not in good[0]["detail"] and mixed in good[3]["detail"]
    bad = targets(
        _scores(
            {**ap, "real": 0.7},
            {"synthetic": 40, "real": 20, "synthetic+real": 60, mixed: 95},
            {"synthetic": 51, "real": 10, "synthetic+real": 64, mixed: 96},
        ),
        ("hrnet",),
    )
    # real beats synthetic+real in AP; synthetic loses 11 points (> 10); synthetic+real 4 (> 3)
    assert [t["met"] for t in bad] == [False, False, False, True]


def test_true_meshes_give_the_nearest_aircraft_its_own_airframe():
    from patriot.evaluation.true_meshes import TrueMeshes
    from patriot.pipelines.outline import outline_model

    airframe = {
        "length_scale": 1.04,
        "span_scale": 0.97,
        "tail_scale": 1.03,
        "stores": ["centre_tank"],
        "canopy_open": False,
        "antennas": True,
        "tie_downs": False,
    }
    truth = {
        0: PosesRecord(
            0, 0.0, None, [DeckPose("AC1", "fa18", 250.0, 10.0, 30.0, 1.0, wings="spread", airframe=airframe)]
        )
    }

    class Dataset:  # what TrueMeshes reads of a RenderedDataset
        pass

    dataset = Dataset()
    dataset.truth = truth
    meshes = TrueMeshes(dataset)
    meshes.frame = 0
    near = DeckPose("T1", "fa18", 251.0, 10.5, 31.0, 0.9, wings="spread")
    far = DeckPose("T2", "fa18", 200.0, 10.0, 0.0, 0.9, wings="spread")
    nominal = outline_model("fa18", "spread")
    own = meshes(near, "spread")
    assert own.triangles.shape != nominal.triangles.shape or not np.allclose(own.triangles, nominal.triangles)
    length = np.ptp(own.triangles[..., 0]) / np.ptp(nominal.triangles[..., 0])
    assert length == pytest.approx(1.04, abs=0.02)  # the fuselage 4 % long (stores hang within it)
    assert meshes(far, "spread") is nominal  # no true aircraft within 5 m: the nominal mesh


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scale", "0"], "--scale must be in"),
        (["--real-scenes", "1"], "--real-scenes must be at least 2"),
        (["--test-cameras", "nope"], "unknown camera 'nope'"),
        (["--epochs", "0"], "--epochs must be at least 1"),
        (["--real-data", "{tmp}/missing"], "not a COCO keypoints dataset"),
    ],
)
def test_bad_input_is_one_line_before_any_work(tmp_path, capsys, args, message):
    out = tmp_path / "exp"
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    assert main(["experiment", "sim2real", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1 and err.startswith("patriot experiment: error:")
    assert not out.exists()


def test_out_refuses_a_directory_patriot_did_not_write(tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    assert main(["experiment", "sim2real", "--out", str(out), "--quiet"]) == 2
    assert "is not a PATRIOT output" in capsys.readouterr().err
    assert (out / "notes.txt").read_text() == "keep me" and sorted(p.name for p in out.iterdir()) == [
        "notes.txt"
    ]


def test_outline_outcomes_sort_each_fused_aircraft_pose():
    from patriot.evaluation.sim2real_scoring import outline_outcomes

    poses = [
        DeckPose("A", "fa18", 0, 0, 0, 1, outline_px=0.4, outline_median_px=0.3),
        DeckPose("S", "fa18", 40, 0, 0, 1, outline_px=0.4, outline_scales=(1.03, 0.97)),
        DeckPose("B", "fa18", 9, 0, 0, 1, outline="mismatch", outline_median_px=0.9),
        DeckPose("C", "e2", 20, 0, 0, 1, outline="unrefined"),
        DeckPose("D", "mh60", 30, 0, 0, 1),
        DeckPose("P", "person", 5, 5, None, 1),
    ]
    assert outline_outcomes([PosesRecord(0, 0.0, None, poses)]) == {
        "refined": 2,
        "scaled": 1,
        "mismatch": 1,
        "unrefined": 1,
        "no_fit": 1,
    }
