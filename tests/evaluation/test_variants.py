"""The report's row groups: which options each pipeline is built with, and how its rows are named."""

from __future__ import annotations

from pathlib import Path

import pytest

from patriot.evaluation import experiment
from patriot.evaluation.experiment import Variant, variants
from patriot.pipelines.outline import OutlineConfig, outline_refiner


def built_with(monkeypatch, variant: Variant, **run_options) -> dict:
    """What :func:`experiment.run_variant` hands the pipeline builder for ``variant``: its name,
    solver and options (the builder is replaced by one that records them and stops the run)."""
    built: dict = {}

    def fake_build(name, *, solver, **options):
        built.update(name=name, solver=solver, **options)
        raise RuntimeError("built")  # stop before running anything

    monkeypatch.setattr(experiment, "build_pipeline", fake_build)
    with pytest.raises(RuntimeError, match="built"):
        experiment.run_variant(None, variant, **run_options)
    return built


def test_the_grouping_goes_to_the_bottom_up_pipelines_only():
    rows = variants(["oracle", "hrnet", "pifpaf"], ["deck"], [0.5], (False, True), grouping="network")
    assert [v.label for v in rows] == [
        "oracle σ=0.5px [deck]",
        "hrnet [deck]",
        "hrnet [deck+outline]",
        "pifpaf [deck, network grouping]",
        "pifpaf [deck+outline, network grouping]",
    ]
    default = variants(["pifpaf"], ["deck"], [], (True,))[0]
    assert default.grouping == "deck" and default.label == "pifpaf [deck+outline]"


def test_a_variant_builds_its_pipeline_with_its_grouping(monkeypatch):
    built = built_with(monkeypatch, Variant("pifpaf", "deck", outline=True, grouping="network"))
    assert built == {
        "name": "pifpaf",
        "solver": "deck",
        "seed": 0,
        "runtime": None,  # build_pipeline's default
        "outline": True,
        "grouping": "network",
    }
    assert built_with(monkeypatch, Variant("hrnet", "deck"), runtime="torch")["runtime"] == "torch"


def test_a_checkpoint_goes_to_the_network_pipelines_and_names_their_rows(monkeypatch, tmp_path):
    weights = tmp_path / "pifpaf_shufflenet.pt"
    rows = variants(["oracle", "pifpaf"], ["deck"], [0.5], (True,), checkpoint=weights)
    assert [v.label for v in rows] == ["oracle σ=0.5px [deck]", "pifpaf (pifpaf_shufflenet) [deck+outline]"]
    assert rows[0].checkpoint is None  # the oracle reads labels: no weights
    built = built_with(monkeypatch, rows[1])
    assert built["checkpoint"] == weights


@pytest.mark.parametrize(
    ("pipelines", "message"),
    [("hrnet,pifpaf", "exactly one network pipeline"), ("oracle", "exactly one network pipeline")],
)
def test_eval_refuses_a_checkpoint_without_one_network_pipeline(tmp_path, capsys, pipelines, message):
    from patriot.cli import main

    weights = tmp_path / "w.pt"
    weights.write_bytes(b"")
    status = main(
        [
            "eval",
            str(tmp_path),
            "--pipelines",
            pipelines,
            "--checkpoint",
            str(weights),
            "--out",
            str(tmp_path / "r"),
        ]
    )
    assert status != 0
    assert message in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_eval_refuses_a_missing_checkpoint(tmp_path, capsys):
    from patriot.cli import main

    missing = tmp_path / "missing.pt"
    status = main(
        [
            "eval",
            str(tmp_path),
            "--pipelines",
            "pifpaf",
            "--checkpoint",
            str(missing),
            "--out",
            str(tmp_path / "r"),
        ]
    )
    assert status != 0
    assert "no such file" in capsys.readouterr().err


def test_a_variant_with_outline_settings_builds_its_pipeline_with_them(monkeypatch):
    """An OutlineConfig in the variant reaches the builder as its ``outline`` option (the builders
    take True, False or a config: :func:`patriot.pipelines.outline.outline_refiner`), and the row
    is named as any refined one."""
    settings = OutlineConfig(min_inliers_to_overrule=100, workers=1)
    variant = Variant("hrnet", "deck", outline=settings)
    assert built_with(monkeypatch, variant)["outline"] is settings
    assert variant.label == "hrnet [deck+outline]"
    assert outline_refiner(settings).config is settings


def test_a_detector_checkpoint_goes_to_the_top_down_pipelines_only(monkeypatch, tmp_path):
    detector = tmp_path / "detector_dusk.pt"
    rows = variants(["oracle", "hrnet", "pifpaf"], ["deck"], [0.5], (True,), detector_checkpoint=detector)
    assert [v.label for v in rows] == [
        "oracle σ=0.5px [deck]",
        "hrnet (detector detector_dusk) [deck+outline]",
        "pifpaf [deck+outline]",  # whole frames: no detector
    ]
    built = built_with(monkeypatch, rows[1])
    assert built["detector_checkpoint"] == detector and "checkpoint" not in built


@pytest.mark.parametrize(
    ("pipelines", "message"), [("oracle,pifpaf", "top-down pipeline"), ("hrnet", "no such file")]
)
def test_eval_refuses_a_detector_checkpoint_it_cannot_use(tmp_path, capsys, pipelines, message):
    from patriot.cli import main

    status = main(
        [
            "eval",
            str(tmp_path),
            "--pipelines",
            pipelines,
            "--detector-checkpoint",
            str(tmp_path / "missing.pt"),
            "--out",
            str(tmp_path / "r"),
        ]
    )
    assert status != 0
    assert message in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


def test_a_people_checkpoint_goes_to_the_top_down_pipelines_only(monkeypatch, tmp_path):
    people = tmp_path / "people_vehicles.pt"
    rows = variants(["oracle", "encdec", "pifpaf"], ["deck"], [0.5], (True,), people_checkpoint=people)
    assert [v.label for v in rows] == [
        "oracle σ=0.5px [deck]",
        "encdec (people people_vehicles) [deck+outline]",
        "pifpaf [deck+outline]",
    ]
    built = built_with(monkeypatch, rows[1])
    assert built["people_checkpoint"] == people and "detector_checkpoint" not in built


@pytest.mark.parametrize(
    ("verb", "pipelines", "weights", "message"),
    [
        ("eval", "oracle,pifpaf", "missing.pt", "top-down pipeline"),
        ("eval", "hrnet", "missing.pt", "no such file"),
        ("eval", "hrnet", "detector.pt", "this is a 'detector' checkpoint, not 'people'"),
        ("track", "oracle", "missing.pt", "top-down pipeline"),
        ("track", "encdec", "detector.pt", "this is a 'detector' checkpoint, not 'people'"),
    ],
)
def test_track_and_eval_refuse_a_people_checkpoint_they_cannot_use(
    tmp_path, capsys, verb, pipelines, weights, message
):
    from patriot.cli import main

    shipped = Path(__file__).parents[2] / "src/patriot/weights"
    checkpoint = shipped / weights if weights == "detector.pt" else tmp_path / weights
    option = ["--pipelines", pipelines] if verb == "eval" else ["--pipeline", pipelines]
    status = main(
        [verb, str(tmp_path), *option, "--people-checkpoint", str(checkpoint), "--out", str(tmp_path / "r")]
    )
    assert status != 0
    assert message in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
