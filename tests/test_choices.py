"""The string options' values come from patriot.choices: the verbs offer them, the code checks them."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from patriot import choices
from patriot.cli import build_parser


def verb_choices(verb: str, option: str) -> tuple[str, ...]:
    """The ``choices`` ``patriot VERB`` offers for ``option``."""
    verbs = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    action = next(a for a in verbs.choices[verb]._actions if option in a.option_strings)
    return tuple(action.choices)


@pytest.mark.parametrize(
    ("verb", "option", "values"),
    [
        ("track", "--solver", choices.SOLVERS),
        ("track", "--grouping", choices.GROUPINGS),
        ("eval", "--grouping", choices.GROUPINGS),
        ("train", "--confidence-loss", choices.CONFIDENCE_LOSS_NAMES),
        ("train", "--heatmap-loss", choices.HEATMAP_LOSS_NAMES),
        ("train", "--tag-push", choices.PUSH_LOSSES),
        ("import", "--pixel-convention", choices.PIXEL_CONVENTIONS),
    ],
)
def test_the_verbs_offer_the_values_of_choices(verb, option, values):
    assert verb_choices(verb, option) == values


def test_the_losses_by_name_are_the_choices():
    from patriot.models.higherhrnet import HEATMAP_LOSSES
    from patriot.models.pifpaf import CONFIDENCE_LOSSES

    assert tuple(CONFIDENCE_LOSSES) == choices.CONFIDENCE_LOSS_NAMES
    assert set(HEATMAP_LOSSES) == set(choices.HEATMAP_LOSS_NAMES)


def test_the_defaults_are_among_the_values():
    assert choices.DEFAULT_SOLVER in choices.SOLVERS
    assert choices.DEFAULT_GROUPING in choices.GROUPINGS


def test_reading_the_choices_loads_no_torch():
    code = "import sys, patriot.choices; print('torch' in sys.modules)"
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True
    )
    assert result.stdout.strip() == "False"
