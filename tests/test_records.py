"""The angle wraps shared by every module: degrees to (−180, 180], radians to (−π, π]."""

from __future__ import annotations

import math

import numpy as np
import pytest

from patriot.errors import PatriotError
from patriot.records import SPEC_POSE_FIELDS, DeckPose, Track, wrap_deg, wrap_rad

# angle, its wrap: the ends of the range by hand (−180 goes to +180), others a whole turn away
CASES = [
    (-540.0, 180.0),
    (-180.0, 180.0),
    (-179.5, -179.5),
    (0.0, 0.0),
    (180.0, 180.0),
    (360.0, 0.0),
    (725.0, 5.0),
]


@pytest.mark.parametrize(("angle", "expected"), CASES)
def test_wrap_deg_of_a_scalar(angle, expected):
    wrapped = wrap_deg(angle)
    assert isinstance(wrapped, float)
    assert wrapped == pytest.approx(expected, abs=1e-12)  # sums of exact binary fractions


def test_wrap_deg_of_an_array_is_the_scalar_wrap_element_wise():
    angles = np.array([angle for angle, _ in CASES])
    np.testing.assert_array_equal(wrap_deg(angles), [wrap_deg(float(a)) for a in angles])
    assert wrap_deg(angles.reshape(7, 1)).shape == (7, 1)


def test_wraps_stay_in_range_and_a_whole_number_of_turns_away(rng):
    angles = rng.uniform(-2000.0, 2000.0, 1000)
    wrapped = wrap_deg(angles)
    assert ((wrapped > -180.0) & (wrapped <= 180.0)).all()
    turns = (angles - wrapped) / 360.0
    np.testing.assert_allclose(turns, np.round(turns), atol=1e-12)  # |angle| ≤ 2000: error ~1e-13
    radians = wrap_rad(np.radians(angles))
    # an independent reference: the argument of the unit complex number (exact but for rounding)
    np.testing.assert_allclose(radians, np.angle(np.exp(1j * np.radians(angles))), atol=1e-9)
    assert wrap_rad(-math.pi) == pytest.approx(math.pi, abs=1e-15)


# --- DeckPose's SPEC 3 fields in and out of a poses file --------------------------------------

SPEC_VALUES = {
    "state": "coasting",
    "predicted": True,
    "last_seen_t": 12.3,
    "age_s": 40.5,
    "stationary": False,
    "side_number": "305",
    "wings": "folded",
    "type_confidence": 0.875,
    "wings_confidence": 0.5,
    "role": "yellow",
    "airframe": {"length_scale": 1.03, "stores": ["wing_tanks"]},
}
POSE_JSON = {"id": "T007", "class": "fa18", "x": 120.5, "y": -3.25, "yaw_deg": 45.0, "confidence": 0.75}


@pytest.mark.parametrize("name", sorted(SPEC_VALUES))
def test_each_spec_field_reads_back_typed_and_writes_after_the_pose(name):
    data = {**POSE_JSON, name: SPEC_VALUES[name]}
    pose = DeckPose.from_json(data)
    assert getattr(pose, name) == SPEC_VALUES[name] and type(getattr(pose, name)) is type(SPEC_VALUES[name])
    assert pose.other == {}
    assert list(pose.to_json().items()) == list(data.items())


def test_every_spec_field_at_once_writes_in_the_spec_order_whatever_the_files_order():
    shuffled = {**POSE_JSON, **dict(reversed(list(SPEC_VALUES.items())))}
    written = DeckPose.from_json(shuffled).to_json()
    assert list(written) == [*POSE_JSON, *SPEC_POSE_FIELDS] and written == shuffled


def test_foreign_fields_of_a_file_are_kept_and_written_back_after_the_spec_ones():
    data = {**POSE_JSON, "squadron": "VFA-27", "wings": "spread", "notes": {"a": [1, 2]}}
    pose = DeckPose.from_json(data)
    assert pose.wings == "spread" and dict(pose.other) == {"squadron": "VFA-27", "notes": {"a": [1, 2]}}
    assert list(pose.to_json()) == [*POSE_JSON, "wings", "squadron", "notes"]


def test_a_flag_that_is_not_true_or_false_is_refused_in_one_line():
    with pytest.raises(PatriotError, match="asset 0: bad value"):
        DeckPose.from_json({**POSE_JSON, "predicted": "yes"}, "asset 0")


def test_stage_fields_are_never_written():
    pose = DeckPose(
        "c", "tractor", 1.0, 2.0, 30.0, camera="pano_1", box=(1.0, 2.0, 3.0, 4.0), role_share=0.5,
        edges_seen=(True, False, True, True), edge_sigma_px=2.0, track_seed="T001", cameras=("a", None),
        member_ids=("x", "y"), rms_px=1.5, yaw_axis=True, axis_sigma_deg=3.0, axis_rival_gap=9.0,
        axis_deg=30.0, outline_px=0.8, outline_points=120, outline="cut", heading_contested=True,
        outline_share=0.5, type_candidates=("fa18", "e2"),
    )  # fmt: skip
    assert list(pose.to_json()) == list(POSE_JSON)


def test_a_tracks_pose_writes_the_track_fields_in_order_rounded():
    track = Track(
        "T001", "fa18", "coasting", t=10.0, x=1.0, y=2.0, yaw_deg=190.0, velocity=np.zeros(3),
        covariance=np.eye(3), confidence=0.9, born_t=1.0000004, last_seen_t=9.1234567, hits=4,
        side_number="305", wings="spread", type_confidence=0.123456, wings_confidence=0.98765,
    )  # fmt: skip
    written = track.to_pose().to_json()
    assert list(written.items())[6:] == [
        ("state", "coasting"),
        ("predicted", True),
        ("last_seen_t", 9.123457),
        ("age_s", 9.0),
        ("stationary", False),
        ("side_number", "305"),
        ("wings", "spread"),
        ("type_confidence", 0.1235),
        ("wings_confidence", 0.9877),
    ]
    assert written["yaw_deg"] == -170.0
    assert DeckPose.from_json(written).to_json() == written


def test_bare_keeps_the_pose_and_drops_everything_else():
    pose = DeckPose("a", "fa18", 1.0, 2.0, 3.0, 0.5, np.eye(3), wings="spread", state="confirmed", camera="c")
    bare = pose.bare()
    assert (bare.id, bare.class_name, bare.x, bare.y, bare.yaw_deg, bare.confidence) == (
        "a",
        "fa18",
        1.0,
        2.0,
        3.0,
        0.5,
    )
    assert bare.covariance is pose.covariance
    assert (bare.wings, bare.state, bare.camera) == (None, None, None)
