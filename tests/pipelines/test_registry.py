"""The pipeline registry: each builder gets the options it declares; a misspelt one is named."""

from __future__ import annotations

import inspect

import pytest

from patriot.errors import PatriotError
from patriot.pipelines.oracle import OraclePipeline
from patriot.pipelines.registry import BUILDERS, build_pipeline, builder_options


def test_shared_options_a_pipeline_does_not_declare_are_dropped():
    pipeline = build_pipeline("oracle", noise_px=0.0, checkpoint="unused.pt", grouping="deck", runtime="onnx")
    assert isinstance(pipeline, OraclePipeline)


def test_a_misspelt_option_is_a_one_line_error_naming_it():
    with pytest.raises(PatriotError, match=r"the oracle pipeline has no option 'nosie_px' \(its options: "):
        build_pipeline("oracle", nosie_px=1.0)


@pytest.mark.parametrize("name", ["hrnet", "encdec", "higherhrnet", "pifpaf"])
def test_a_network_pipeline_names_the_option_before_loading_weights(tmp_path, name):
    # an absent checkpoint would be its own error: the option is checked first
    with pytest.raises(PatriotError, match=f"the {name} pipeline has no option 'batch_camera'"):
        build_pipeline(name, checkpoint=tmp_path / "absent.pt", batch_camera=False)


def test_no_builder_swallows_options_and_each_takes_the_verbs_outline_option():
    for name, builder in BUILDERS.items():
        parameters = inspect.signature(builder()).parameters.values()
        assert all(p.kind != inspect.Parameter.VAR_KEYWORD for p in parameters), name
        assert ("outline" in builder_options(builder())) == (name != "oracle")
