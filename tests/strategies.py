"""Hypothesis strategies for fuzzing readers: arbitrary JSON, and valid documents with one mutation.

A *mutation* of a JSON document picks one place in it (an object's key or a list's item, at any
depth) and replaces its value (with a value of another type, NaN or ±infinity, a huge or negative
number, unicode text, a deeply nested list), deletes it, or adds an unknown key beside it.
"""

from __future__ import annotations

import copy
import json
from typing import Any

from hypothesis import strategies as st

#: Scalars a reader may meet: every JSON type, Python's NaN and infinities (json.dumps writes them),
#: numbers at and beyond float and int64 range, text from the whole of unicode.
SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(),
    st.sampled_from([0, -1, 2**31, -(2**63), 2**64, 10**30]),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([float("nan"), float("inf"), float("-inf"), 1e308, -1e308, 5e-324, -0.0]),
    st.text(max_size=12),
    st.sampled_from(["", " ", "\x00", "é", "🛩", "../../etc/passwd", "1e9999", "NaN"]),
)

#: Any JSON value, nested a few levels (lists and objects of scalars and of each other).
JSON = st.recursive(
    SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)

NESTING_DEPTH = 200  # deep enough for any reader that walks structure by recursion to notice


def deeply_nested(depth: int = NESTING_DEPTH) -> Any:
    """``[[[ ... ]]]`` ``depth`` levels deep."""
    value: Any = []
    for _ in range(depth):
        value = [value]
    return value


def places(document: Any, path: tuple = ()) -> list[tuple]:
    """Every path (keys and indices from the root) to a value inside ``document``."""
    found = []
    if isinstance(document, dict):
        for key, value in document.items():
            found.append((*path, key))
            found.extend(places(value, (*path, key)))
    elif isinstance(document, list):
        for index, value in enumerate(document):
            found.append((*path, index))
            found.extend(places(value, (*path, index)))
    return found


@st.composite
def mutated(draw: st.DrawFn, document: Any) -> Any:
    """``document`` (not modified) with one mutation (module doc), as a new document."""
    result = copy.deepcopy(document)
    path = draw(st.sampled_from(places(result) or [()]))
    if not path:
        return draw(JSON)
    parent = result
    for step in path[:-1]:
        parent = parent[step]
    last = path[-1]
    action = draw(st.sampled_from(["replace", "replace", "delete", "extra_key", "nest"]))
    if action == "replace":
        parent[last] = draw(JSON)
    elif action == "nest":
        parent[last] = deeply_nested()
    elif action == "delete":
        del parent[last]
    elif isinstance(parent, dict):
        parent[draw(st.text(min_size=1, max_size=8))] = draw(JSON)
    else:
        parent.append(draw(JSON))
    return result


def near_valid_or_arbitrary(document: Any) -> st.SearchStrategy[Any]:
    """Mostly one-mutation variants of ``document``, sometimes any JSON at all."""
    return st.one_of(mutated(document), mutated(document), mutated(document), JSON)


def json_text(value: Any) -> str:
    """``value`` as JSON text, NaN and infinities as Python's json writes them."""
    return json.dumps(value)
