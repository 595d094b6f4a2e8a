"""A fused person's birth evidence (cross-camera absence) and the rule that confirms by it, on
constructed cameras whose boxes are the body's projection by OpenCV's ``projectPoints``."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from patriot.errors import PatriotError
from patriot.geometry.camera import Camera, look_at_rotation
from patriot.geometry.outline import silhouette_mask
from patriot.pipelines.ground_assets import GroundAssetPlacer, GroundBox
from patriot.pipelines.person_evidence import PersonEvidenceConfig, aircraft_occluders, camera_views
from patriot.records import DeckPose
from patriot.tracking.lifecycle import DETECTED_PERSON_LIFECYCLE, Lifecycle
from patriot.tracking.tracker import DeckTracker, TrackerConfig
from tests.geometry.test_person_height import body_points, opencv_pixels

SPOT = np.array([120.0, 0.0])  # the deck point, metres
SCORE = 0.8  # the detector's score of each box
STEPS = 20
EVIDENCE_RULE = Lifecycle(
    0.4, confirm_hits=4, confirm_window=5, confirm_at_start=False, confirm_evidence=3.0, evidence_hits=2
)
HITS_RULE = Lifecycle(0.5, confirm_hits=4, confirm_window=5, confirm_at_start=False)


def camera(name: str, position: tuple[float, float, float], target: np.ndarray = SPOT) -> Camera:
    """A 960×540 camera at ``position`` looking at the deck point ``target``."""
    position = np.asarray(position, float)
    R = look_at_rotation(position, np.array([*target, 0.0]))
    K = np.array([[760.0, 0.0, 479.5], [0.0, 760.0, 269.5], [0.0, 0.0, 1.0]])
    return Camera(name, 960, 540, K, np.zeros(5), R, -R @ position)


CAMERAS = {c.name: c for c in (camera("aft", (177.0, -27.0, 22.0)), camera("port", (70.0, 40.0, 15.0)))}


def person_box(cam: Camera, spot: np.ndarray = SPOT) -> np.ndarray:
    """The box [x0, y0, x1, y1] px of an upright 1.8 m body of 0.2 m radius on ``spot``, by OpenCV."""
    pixels = opencv_pixels(cam, body_points(spot, 0.2, 16))
    return np.array([*pixels.min(axis=0), *pixels.max(axis=0)])


def fused_person(names: tuple[str, ...]):
    """The ground stage's fused person from boxes on the body in the cameras ``names``."""
    boxes = [GroundBox(n, "person", person_box(CAMERAS[n]), SCORE, source=f"{n}#0") for n in names]
    fused, _ = GroundAssetPlacer()(boxes, CAMERAS)
    people = [p for p in fused if p.class_name == "person"]
    assert len(people) == 1
    return people[0]


def first_reported(pose, rule: Lifecycle) -> int | None:
    """The first step (1-based) at which a tracker with ``rule`` for people reports ``pose``, given
    it every step at 5 Hz; None: never within :data:`STEPS`."""
    config = TrackerConfig(high_confidence=0.3)
    config.lifecycles = {"person": rule}
    tracker = DeckTracker(config)
    for step in range(STEPS):
        if tracker.update(0.2 * step, [replace(pose, id="D0")]):
            return step + 1
    return None


def test_both_cameras_view_the_spot_with_a_person_sized_body():
    for cam in CAMERAS.values():
        (view,) = camera_views(cam, SPOT[None], PersonEvidenceConfig())
        box = person_box(cam)
        assert view.viewed
        # the foot pixel is the projected deck point: the box's bottom centre lies within a
        # pixel of it (the body's 0.2 m radius is under a pixel's width at 60-80 m)
        assert np.hypot(view.foot_px[0] - (box[0] + box[2]) / 2, view.foot_px[1] - box[3]) < 2.0
        # the expected height is the projected body's, within the radius' share of it
        assert view.height_px == pytest.approx(box[3] - box[1], rel=0.1)


def test_a_camera_behind_the_island_does_not_view_the_spot():
    spot = np.array([192.0, -45.0])
    behind = camera("behind", (192.0, -15.0, 10.0), spot)
    (view,) = camera_views(behind, spot[None], PersonEvidenceConfig())
    assert view.height_px > PersonEvidenceConfig().min_height_px  # near and tall: only the wall hides it
    assert not view.viewed


def test_a_person_seen_by_two_cameras_carries_both_boxes_log_odds():
    pose = fused_person(("aft", "port"))
    assert pose.birth_evidence == pytest.approx(2 * math.log(SCORE / (1 - SCORE)), abs=1e-3)


def test_a_person_seen_by_two_cameras_is_confirmed_in_fewer_steps():
    pose = fused_person(("aft", "port"))
    with_evidence, by_hits = first_reported(pose, EVIDENCE_RULE), first_reported(pose, HITS_RULE)
    assert with_evidence == EVIDENCE_RULE.evidence_hits
    assert by_hits == HITS_RULE.confirm_hits
    assert with_evidence < by_hits


def test_a_fixed_point_one_camera_sees_and_another_viewing_it_misses_is_never_confirmed():
    pose = fused_person(("aft",))  # the port camera views the spot and has no box on it
    miss = math.log(1.0 - PersonEvidenceConfig().detection_probability)
    assert pose.birth_evidence == pytest.approx(math.log(SCORE / (1 - SCORE)) + miss, abs=1e-3)
    assert first_reported(pose, EVIDENCE_RULE) is None
    assert first_reported(pose, HITS_RULE) == HITS_RULE.confirm_hits  # hits alone take it


def test_a_box_near_the_spot_in_the_other_camera_is_no_miss():
    # the port camera's box is on the body but its foot ray lands 3 m beyond it, along the line of
    # sight (a foot cut short): too far to fuse, a few pixels off in the image, so no miss
    along = SPOT - CAMERAS["port"].center[:2]
    shifted = person_box(CAMERAS["port"], SPOT + 3.0 * along / np.linalg.norm(along))
    boxes = [
        GroundBox("aft", "person", person_box(CAMERAS["aft"]), SCORE, source="aft#0"),
        GroundBox("port", "person", shifted, SCORE, source="port#0"),
    ]
    fused, _ = GroundAssetPlacer()(boxes, CAMERAS)
    near = min(fused, key=lambda p: math.hypot(p.x - SPOT[0], p.y - SPOT[1]))
    assert near.cameras == ("aft",)
    assert near.birth_evidence == pytest.approx(math.log(SCORE / (1 - SCORE)), abs=1e-3)


def test_the_rule_sums_the_evidence_of_its_last_window_of_steps():
    # evidence −1 nat a step for six steps, then +2: the window of 5 steps sums 2 − 4 = −2 at the
    # seventh step, 4 − 3 = 1 at the eighth, 6 − 2 = 4 ≥ 3 at the ninth (confirmed, with 3 hits
    # favouring a person of the 4 the hit path asks); a running sum from birth would still be
    # below 0 there
    pose = replace(fused_person(("aft", "port")), id="D0")
    config = TrackerConfig(high_confidence=0.3)
    config.lifecycles = {"person": EVIDENCE_RULE}
    tracker = DeckTracker(config)
    evidence = [-1.0] * 6 + [2.0] * 4
    reported = [
        bool(tracker.update(0.2 * i, [replace(pose, birth_evidence=e)])) for i, e in enumerate(evidence)
    ]
    assert reported.index(True) == 8


def test_a_modest_single_camera_sighting_is_confirmed_by_its_hits_that_favour_a_person():
    # +0.3 nats a step (one camera at a score of 0.57): never the 3 nats, but each step favours
    # a person: confirmed at the rule's fourth hit, as by hits alone; at −0.3 never
    pose = replace(fused_person(("aft", "port")), id="D0")
    for nats, expected in ((0.3, EVIDENCE_RULE.confirm_hits), (-0.3, None)):
        assert first_reported(replace(pose, birth_evidence=nats), EVIDENCE_RULE) == expected


def test_a_rule_asking_for_infinite_evidence_is_refused():
    with pytest.raises(PatriotError, match="confirm_evidence"):
        Lifecycle(0.5, 2, 5, confirm_evidence=math.inf)
    with pytest.raises(PatriotError, match="evidence_hits"):
        Lifecycle(0.5, 2, 5, confirm_evidence=1.0, evidence_hits=6)


def test_the_shipped_rule_confirms_two_cameras_sooner_and_never_the_point_one_misses():
    rule = DETECTED_PERSON_LIFECYCLE
    assert rule.confirm_evidence is not None
    seen_twice = first_reported(fused_person(("aft", "port")), rule)
    assert seen_twice == rule.evidence_hits < rule.confirm_hits
    assert first_reported(fused_person(("aft",)), rule) is None


def aircraft_across_the_line_of_sight(cam: Camera, spot: np.ndarray = SPOT, before_m: float = 5.0):
    """A spread F/A-18 ``before_m`` in front of ``spot`` on the line from ``cam`` to it, its
    fuselage across that line."""
    towards = cam.center[:2] - spot
    towards /= np.linalg.norm(towards)
    at = spot + before_m * towards
    yaw = math.degrees(math.atan2(towards[1], towards[0])) + 90.0
    return DeckPose("AC1", "fa18", float(at[0]), float(at[1]), yaw, 1.0, wings="spread")


def test_a_person_behind_an_aircraft_is_hidden_from_that_camera_not_missed():
    """The aft camera's line of sight to the spot passes through an aircraft parked in front of
    it: the person's foot pixel lies inside the aircraft's projected silhouette (the outline
    stage's rasterised mesh, :func:`patriot.geometry.outline.silhouette_mask`, the image-space
    reference for the 3-D segment test), so that camera's empty view is no miss."""
    cam = CAMERAS["aft"]
    aircraft = aircraft_across_the_line_of_sight(cam)
    (occluder,) = aircraft_occluders([aircraft])
    (view,) = camera_views(cam, SPOT[None], PersonEvidenceConfig())
    mask = silhouette_mask(occluder, cam, (cam.height, cam.width))
    foot = np.round(view.foot_px).astype(int)
    assert mask[foot[1], foot[0]] > 0
    assert view.viewed and not camera_views(cam, SPOT[None], PersonEvidenceConfig(), [occluder])[0].viewed

    boxes = [GroundBox("port", "person", person_box(CAMERAS["port"]), SCORE, source="port#0")]
    alone, _ = GroundAssetPlacer()(boxes, CAMERAS)
    hidden, _ = GroundAssetPlacer()(boxes, CAMERAS, aircraft=[aircraft])
    miss = math.log(1.0 - PersonEvidenceConfig().detection_probability)
    assert alone[0].birth_evidence == pytest.approx(math.log(SCORE / (1 - SCORE)) + miss, abs=1e-3)
    assert hidden[0].birth_evidence == pytest.approx(math.log(SCORE / (1 - SCORE)), abs=1e-3)


def test_an_aircraft_beside_the_line_of_sight_hides_nothing():
    cam = CAMERAS["aft"]
    beside = aircraft_across_the_line_of_sight(cam)
    beside = replace(beside, x=beside.x + 25.0, y=beside.y + 25.0)  # well off the line
    (occluder,) = aircraft_occluders([beside])
    assert camera_views(cam, SPOT[None], PersonEvidenceConfig(), [occluder])[0].viewed
    without_heading = replace(aircraft_across_the_line_of_sight(cam), yaw_deg=None)
    assert aircraft_occluders([without_heading]) == []  # no heading: no mesh to place
