"""Coverage against the renderer: what the coverage model says each camera sees of the deck is
what the headless OpenGL renderer draws there (deck, or the island in front of it)."""

from __future__ import annotations

import numpy as np
import pytest

from patriot.evaluation.coverage import island_occluders
from patriot.geometry.camera import in_image, project_points
from patriot.geometry.coverage import camera_coverage, deck_grid
from patriot.synth.cameras import scale_camera
from tests.egl import skip_without_egl


@pytest.fixture(scope="module")
def renderer():
    skip_without_egl()
    from patriot.synth.gl_renderer import GLRenderer
    from patriot.synth.scenario import Environment
    from patriot.synth.scene import build_scene

    gl = GLRenderer(shadow_size=256)
    gl.prepare(build_scene([], [], Environment()))
    yield gl
    gl.release()


@pytest.mark.parametrize("name", ["pano_1", "pano_4", "fixed_fwd", "fixed_aft"])
def test_coverage_agrees_with_the_rendered_ids(renderer, rig, deck, name):
    from patriot.synth.scene import ID_ISLAND, ID_SHIP

    camera = scale_camera(next(c for c in rig if c.name == name), 0.5)  # 960 × 540: same views
    grid = deck_grid(deck.outline, 1.0, deck.stands_on)
    coverage = camera_coverage(camera, grid, island_occluders(deck), 17.1, deck.outline)
    ids = renderer.render(camera).instance_id
    points = np.column_stack([grid.centres()[grid.on_deck], np.zeros(grid.on_deck.sum())])
    pixels, depth = project_points(camera, points)
    inside = in_image(camera, pixels, depth)
    u = np.clip(np.round(pixels[inside, 0]).astype(int), 0, camera.width - 1)
    v = np.clip(np.round(pixels[inside, 1]).astype(int), 0, camera.height - 1)
    drawn = ids[v, u]
    sees = coverage.sees[grid.on_deck][inside]
    assert sees.sum() > 500  # each of these cameras sees a good part of the deck
    # Hidden cells are drawn as island, seen ones never are.
    assert np.all(drawn[~sees] == ID_ISLAND)
    assert not np.any(drawn[sees] == ID_ISLAND)
    # Seen cells are drawn as deck, but for a few at the deck's edge, where the pixel nearest a
    # cell centre within 0.5 m of the outline can show the sea beyond it: 0.5 % at most.
    assert np.mean(drawn[sees] == ID_SHIP) > 0.995
    shares = coverage.image_deck_share, coverage.image_island_share
    # 20,000 sampled pixels against all 518,400 drawn: a share to ±0.01 (binomial σ ≤ 0.0035)
    assert shares[0] == pytest.approx(np.mean(ids == ID_SHIP), abs=0.01)
    assert shares[1] == pytest.approx(np.mean(ids == ID_ISLAND), abs=0.01)
