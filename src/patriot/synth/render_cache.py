"""A cache of rendered scenarios keyed by their content, so a suite is rendered only once.

Each scenario renders (through :func:`patriot.synth.dataset.render_scenario`, the code path of
``patriot render``) into ``CACHE/<scenario name>-<key>/``, where the key is the first 16 hex digits
of the sha256 of what decides the pictures: the scenario file's JSON, the cameras it resolves to
(so a changed rig preset renders again), the resolution scale and the renderer. An entry is
reused when it holds the PATRIOT output marker and its ``annotations.json`` (a render is moved into
place only when complete). The cache never deletes anything: an entry path that exists and is not
a PATRIOT output is refused (one line) before anything is rendered, and other files in ``CACHE``
are left alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from patriot.io import read_json
from patriot.outputs import OutputDir, is_patriot_output, prepare_output_dir
from patriot.synth.dataset import RenderOptions, render_scenario
from patriot.synth.suites import SuiteScenario, canonical_hash

CACHE_FORMAT = 1  # bump when a render of the same inputs would differ


@dataclass(frozen=True)
class CacheEntry:
    """Where one scenario's render lives in the cache; ``cached``: already rendered there."""

    item: SuiteScenario
    path: Path
    key: str
    cached: bool
    target: OutputDir | None  # the checked output directory to render into (None when cached)


def render_key(item: SuiteScenario, scale: float, renderer: str = "gl") -> str:
    """16 hex digits naming a render of ``item`` at ``scale`` with ``renderer``."""
    return canonical_hash(
        {
            "format": CACHE_FORMAT,
            "scenario": read_json(item.path),
            "cameras": [camera.to_json() for camera in item.scenario.cameras],
            "scale": scale,
            "renderer": renderer,
        }
    )[:16]


def plan_cache(
    items: Sequence[SuiteScenario], cache_dir: Path, scale: float, renderer: str = "gl"
) -> list[CacheEntry]:
    """Each scenario's cache entry, every one checked before anything is rendered."""
    entries = []
    for item in items:
        key = render_key(item, scale, renderer)
        path = Path(cache_dir) / f"{item.scenario.name}-{key}"
        cached = is_patriot_output(path) and (path / "annotations.json").is_file()
        target = None if cached else prepare_output_dir(path, "eval", flag="--cache")
        entries.append(CacheEntry(item, path, key, cached, target))
    return entries


def render_entry(entry: CacheEntry, scale: float, *, progress: bool = True, renderer: str = "gl") -> Path:
    """The entry's dataset directory, rendered first when it is not cached."""
    if entry.target is not None:
        options = RenderOptions(scale=scale, progress=progress, renderer=renderer)
        render_scenario(entry.item.scenario, entry.target, options)
    return entry.path
