"""solve_keypoint_sets: the batched deck solver gives the scipy reference's poses, per camera and fused."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from patriot.assets import load_aircraft
from patriot.data.rendered import FrameSet
from patriot.geometry.deck_pose_batch import solve_deck_poses, solve_deck_poses_scipy
from patriot.geometry.pose import observe_keypoints
from patriot.pipelines.solving import candidate_types, estimate_from_keypoints, solve_keypoint_sets
from patriot.records import DeckPose, Keypoints
from patriot.tracking import DeckTracker, TrackerConfig
from tests.pose_fields import carried


def fleet(rng, aircraft: int = 8) -> list[DeckPose]:
    """True poses of aircraft 25 m apart along the deck, the three types and both wing models."""
    return [
        DeckPose(
            f"AC{index}",
            ["fa18", "e2", "mh60"][index % 3],
            60.0 + 25.0 * index,
            float(rng.uniform(-20, 30)),
            float(rng.uniform(-180, 180)),
            wings=["spread", "folded"][index % 2],
        )
        for index in range(aircraft)
    ]


def observed_sets(rig, rng, poses: list[DeckPose]) -> list[Keypoints]:
    """The poses' keypoints (0.8 px noise) in every camera that sees at least 8 of them."""
    sets = []
    for pose in poses:
        model = load_aircraft(pose.class_name).points(pose.wings)
        yaw = math.radians(pose.yaw_deg)
        for o in observe_keypoints(rig, model, pose.x, pose.y, yaw, noise_px=0.8, rng=rng, min_visible=8):
            sets.append(
                Keypoints(o.camera.name, pose.class_name, np.nan_to_num(o.pixels), o.weights, pose.id)
            )
    return sets


def keypoint_sets(rig, rng, aircraft: int = 8) -> list[Keypoints]:
    return observed_sets(rig, rng, fleet(rng, aircraft))


def predicted(poses: list[DeckPose], rng, error_m: float = 0.3, error_deg: float = 1.0) -> list[DeckPose]:
    """A tracker's predictions of the poses: off by ``error_m`` and ``error_deg``, ids T…."""
    out = []
    for pose in poses:
        angle = rng.uniform(0, 2 * math.pi)
        out.append(
            DeckPose(
                "T" + pose.id,
                pose.class_name,
                pose.x + error_m * math.cos(angle),
                pose.y + error_m * math.sin(angle),
                pose.yaw_deg + error_deg,
                wings=pose.wings,
            )
        )
    return out


class CountingSolver:
    """solve_deck_poses, counting the problems of each batch and the closed-form seeds it needed."""

    def __init__(self):
        self.batches: list[int] = []
        self.seeded = 0

    def __call__(self, problems):
        self.batches.append(len(problems))
        self.seeded += sum(p.init is None for p in problems)
        return solve_deck_poses(problems)


def test_batched_and_scipy_paths_give_the_same_poses(rig, rng):
    sets = keypoint_sets(rig, rng)
    cameras = {c.name: c for c in rig}
    batched = solve_keypoint_sets(sets, cameras)
    reference = solve_keypoint_sets(sets, cameras, solve_deck=solve_deck_poses_scipy)
    assert len(batched[0]) >= 6 and any(p.cameras for p in batched[0])  # joint solves ran
    for mine_list, theirs_list in zip(batched, reference, strict=True):
        assert len(mine_list) == len(theirs_list)
        for mine, theirs in zip(mine_list, theirs_list, strict=True):
            assert carried(mine, rms_px=0) == carried(theirs, rms_px=0)  # wings, camera(s)
            # two least-squares solvers, each stopping at its own convergence test: they agree to
            # those tests (the bounds of assert_same in tests/geometry/test_deck_pose_batch.py),
            # not to the last bit, and far above any CPU's float64 rounding
            assert (mine.rms_px or 0) == pytest.approx(theirs.rms_px or 0, abs=2e-3)
            assert abs(mine.x - theirs.x) <= 1e-4 and abs(mine.y - theirs.y) <= 1e-4
            assert abs(mine.yaw_deg - theirs.yaw_deg) <= math.degrees(1e-5)


def test_pnp_svd_path_does_not_use_the_deck_solver(rig, rng):
    def no_deck(problems):
        raise AssertionError("pnp-svd must not call the deck solver")

    fused, camera_poses = solve_keypoint_sets(
        keypoint_sets(rig, rng, 3), {c.name: c for c in rig}, "pnp-svd", solve_deck=no_deck
    )
    assert fused and camera_poses


def test_one_camera_cropping_an_aircraft_twice_gives_one_aircraft(rig, rng):
    """A second, worse keypoint set of the same aircraft from the same camera (two detector boxes)
    is dropped instead of becoming a false asset; other cameras' views still fuse with the first."""
    sets = keypoint_sets(rig, rng, 2)
    cameras = {c.name: c for c in rig}
    clean_fused, clean_camera = solve_keypoint_sets(sets, cameras)
    first = sets[0]
    twin = Keypoints(
        first.camera,
        first.class_name,
        first.xy + rng.normal(0, 3.0, first.xy.shape),
        first.confidence,
        "twin",
    )
    fused, camera_poses = solve_keypoint_sets([*sets, twin], cameras)
    assert len(fused) == len(clean_fused) == 2
    assert len(camera_poses) == len(clean_camera)
    for mine, clean in zip(fused, clean_fused, strict=True):  # the sharper set was kept
        assert abs(mine.x - clean.x) < 1e-6 and abs(mine.y - clean.y) < 1e-6
    # with the suppression off (a radius below the twins' distance), the twin is a third asset
    assert len(solve_keypoint_sets([*sets, twin], cameras, duplicate_fraction=1e-8)[0]) == 3
    # the detector calling the same aircraft an E-2 in a second box: the E-2 model fits its
    # F/A-18 keypoints worse, so that pose goes, not a third asset of another class
    other_type = Keypoints(first.camera, "e2", twin.xy, first.confidence, "e2-twin")
    fused, camera_poses = solve_keypoint_sets([*sets, other_type], cameras)
    assert [pose.class_name for pose in fused] == [pose.class_name for pose in clean_fused]
    classes = sorted(pose.class_name for pose in camera_poses)
    assert classes == sorted(pose.class_name for pose in clean_camera)  # the F/A-18 pose stayed


def test_track_priors_seed_the_solves_and_give_the_same_poses(rig, rng):
    """Sets matching a predicted pose start there, with the track's wing model only (no closed-form
    seed, one solve instead of two), and reach the poses the unseeded solves reach."""
    truth = fleet(rng, 6)
    sets = observed_sets(rig, rng, truth)
    cameras = {c.name: c for c in rig}
    unseeded, unseeded_cameras = solve_keypoint_sets(sets, cameras)
    solver = CountingSolver()
    seeded, seeded_cameras = solve_keypoint_sets(
        sets, cameras, solve_deck=solver, priors=predicted(truth, rng)
    )
    assert solver.seeded == 0  # every set matched its prediction
    assert solver.batches[0] == len(sets)  # one wing model per set, not two
    by_id = {p.id: p for p in truth}
    for pose in seeded_cameras:  # each set was seeded by its own aircraft's track
        true = by_id[pose.track_seed.removeprefix("T")]
        assert math.hypot(pose.x - true.x, pose.y - true.y) < 0.5
    assert len(seeded) == len(unseeded) == len(truth)
    for mine, theirs in zip([*seeded, *seeded_cameras], [*unseeded, *unseeded_cameras], strict=True):
        assert mine.wings == theirs.wings
        assert abs(mine.x - theirs.x) < 1e-3 and abs(mine.y - theirs.y) < 1e-3
        assert abs(mine.yaw_deg - theirs.yaw_deg) < 1e-3


def test_a_track_with_the_wrong_wings_still_finds_the_right_ones(rig, rng):
    truth = fleet(rng, 2)  # AC0 spread, AC1 folded
    sets = observed_sets(rig, rng, truth)
    priors = predicted(truth, rng)
    for prior in priors:
        prior.wings = "folded" if prior.wings == "spread" else "spread"
    solver = CountingSolver()
    _, camera_poses = solve_keypoint_sets(sets, {c.name: c for c in rig}, solve_deck=solver, priors=priors)
    assert solver.batches[1] > 0  # the other wing model was tried where the track's rejected keypoints
    by_id = {p.id: p for p in truth}
    for pose in camera_poses:
        true = by_id[pose.track_seed.removeprefix("T")]
        assert pose.wings == true.wings
        assert math.hypot(pose.x - true.x, pose.y - true.y) < 0.5


def test_a_prediction_far_from_the_keypoints_seeds_nothing(rig, rng):
    truth = fleet(rng, 3)
    sets = observed_sets(rig, rng, truth)
    solver = CountingSolver()
    far = predicted(truth, rng, error_m=15.0)
    _, camera_poses = solve_keypoint_sets(sets, {c.name: c for c in rig}, solve_deck=solver, priors=far)
    assert solver.seeded == 2 * len(sets)  # closed-form seeds and both wing models, as without priors
    assert not any(p.track_seed is not None for p in camera_poses)


def test_cameras_disagreeing_on_the_aircraft_type_give_one_aircraft_of_the_fitting_type(rig, rng):
    """One camera's detector calls an F/A-18 an E-2: its pose groups with the other cameras' (not a
    second, false aircraft), and the joint solve keeps the type whose model fits the keypoints."""
    sets = keypoint_sets(rig, rng, 2)
    cameras = {c.name: c for c in rig}
    clean, _ = solve_keypoint_sets(sets, cameras)
    views = [k for k in sets if k.asset_id == "AC0"]
    assert len(views) >= 2 and clean[0].class_name == "fa18"
    relabelled = Keypoints(views[0].camera, "e2", views[0].xy, views[0].confidence, "AC0")
    mixed = [relabelled if k is views[0] else k for k in sets]
    fused, _ = solve_keypoint_sets(mixed, cameras)
    assert [pose.class_name for pose in fused] == [pose.class_name for pose in clean]
    assert math.hypot(fused[0].x - clean[0].x, fused[0].y - clean[0].y) < 0.05
    # seeded from tracks, the same aircraft and types
    for index, pose in enumerate(clean):
        pose.id = f"AC{index}"  # track ids T… from these
    tracked, _ = solve_keypoint_sets(mixed, cameras, priors=predicted(clean, rng))
    assert [pose.class_name for pose in tracked] == [pose.class_name for pose in clean]
    assert math.hypot(tracked[0].x - clean[0].x, tracked[0].y - clean[0].y) < 0.05


def test_a_group_is_solved_as_its_tracks_types_and_as_every_type_where_no_track_seeded_it():
    """The types a group's joint solve tries (:func:`candidate_types`)."""

    def member(class_name, seed=None):
        return DeckPose("", class_name, 0.0, 0.0, 0.0, 0.9, None, camera="c", track_seed=seed or None)

    tracks = {"T1": ("fa18",), "T2": ("mh60", "fa18")}
    assert candidate_types([member("e2"), member("fa18", "T1")], tracks) == ["fa18"]
    # a track unsure of its type: its rivals are fitted, whatever the cameras named
    assert candidate_types([member("e2", "T2")], tracks) == ["fa18", "mh60"]
    # no one track seeded the group (none, an unknown one, two): no track is sure of it, every
    # aircraft type is fitted, whatever the cameras named
    every = ["e2", "fa18", "mh60"]
    assert candidate_types([member("e2"), member("fa18")], tracks) == every
    assert candidate_types([member("fa18")], tracks) == every
    assert candidate_types([member("fa18")], {}) == every  # a tracker with no tracks yet
    assert candidate_types([member("e2", "T9"), member("fa18")], tracks) == every
    assert candidate_types([member("e2", "T2"), member("fa18", "T1")], tracks) == every
    # a pipeline that does not follow the tracker: the types its cameras named
    assert candidate_types([member("e2"), member("fa18")], None) == ["e2", "fa18"]
    assert candidate_types([member("fa18")], None) == ["fa18"]


def test_an_unsure_track_has_its_rival_types_fitted_and_the_fits_reach_the_pose(rig, rng):
    """A folded E-2 whose every camera's detector says F/A-18, seeded from a track unsure between
    the three types: each type is fitted to the same keypoints, and the E-2's model (the true one)
    fits best: the fused pose is an E-2, its evidence the cameras' F/A-18 votes and all three fits."""
    truth = DeckPose("AC0", "e2", 150.0, 10.0, 30.0, wings="folded")
    sets = [
        Keypoints(k.camera, "fa18", k.xy, k.confidence * 0.8, f"{k.camera}#0")
        for k in observed_sets(rig, rng, [truth])
    ]
    (prior,) = predicted([truth], rng)
    prior.class_name, prior.type_candidates = "fa18", ("fa18", "e2", "mh60")
    (fused,), _ = solve_keypoint_sets(sets, {c.name: c for c in rig}, priors=[prior])
    evidence = fused.type_evidence
    assert fused.class_name == "e2" and math.hypot(fused.x - truth.x, fused.y - truth.y) < 0.1
    assert sorted(f.class_name for f in evidence.fits) == ["e2", "fa18", "mh60"]
    rms = {f.class_name: f.rms_px for f in evidence.fits}
    assert rms["e2"] < 2.0 < 10.0 < min(rms["fa18"], rms["mh60"])  # 0.8 px noise vs a wrong model
    assert [name for name, _ in evidence.votes] == ["fa18"] * len(sets)
    # a set cropped at a track's prediction carries the track's class: not a detector's vote
    cropped = [Keypoints(k.camera, k.class_name, k.xy, k.confidence, f"{k.camera}#1@T1") for k in sets]
    (fused,), _ = solve_keypoint_sets(cropped, {c.name: c for c in rig}, priors=[prior])
    assert fused.type_evidence.votes == ()


def test_a_folded_e2_the_detector_calls_an_fa18_is_tracked_as_one_e2(rig, rng):
    """Solver and tracker in a loop over 3 s: a parked, folded E-2 that every camera's detector
    calls an F/A-18 (keypoints with 3 px noise). One camera's F/A-18 solve alone lands metres off
    (two aircraft at the first step, one E-2 from the second, as the new track is unsure and its
    rival types are fitted); from then on one track, an E-2, whose probability stays above 0.75:
    the detector's steady F/A-18 vote takes it under 0.9 (unsure_below) within a few steps, and the
    fits of the rivals, then asked for, put it back (0.84–0.99 measured)."""
    cameras = {c.name: c for c in rig}
    model = load_aircraft("e2").points("folded")
    tracker = DeckTracker(TrackerConfig(confirm_at_start=True, high_confidence=0.3))
    for step in range(30):
        t = step / 10.0
        seen = observe_keypoints(
            rig, model, 150.0, 10.0, math.radians(30.0), noise_px=3.0, rng=rng, min_visible=8
        )
        sets = [
            Keypoints(o.camera.name, "fa18", np.nan_to_num(o.pixels), 0.8 * o.weights, f"{o.camera.name}#0")
            for o in seen
        ]
        fused, _ = solve_keypoint_sets(sets, cameras, priors=tracker.predictions(t))
        for index, pose in enumerate(fused):
            pose.id = f"D{index}"
        reported = tracker.update(t, fused)
        if step >= 2:
            (track,) = reported
            assert track.class_name == "e2" and track.wings == "folded"
            assert track.type_confidence > 0.75
            assert math.hypot(track.x - 150.0, track.y - 10.0) < 0.5


def test_sets_that_fail_to_solve_or_have_too_few_keypoints_become_unsolved_measurements(rig, rng):
    solved = keypoint_sets(rig, rng, aircraft=2)
    garbage = Keypoints("fixed_fwd", "fa18", np.full((17, 2), 500.0), np.r_[np.ones(4), np.zeros(13)], "bad")
    few = Keypoints(
        "fixed_fwd", "fa18", rng.uniform(100, 900, (17, 2)), np.r_[0.0, 0.7, 0.9, np.zeros(14)], "few"
    )
    cameras = {camera.name: camera for camera in rig}
    estimate = estimate_from_keypoints(
        FrameSet(0, 0.0, {}), cameras, [*solved, garbage], "deck", {}, unsolved=[few], keypoint_sigma_px=2.0
    )
    assert len(estimate.poses) == 2  # the two solvable aircraft are solved
    by_id = {m.asset_id: m for m in estimate.unsolved}
    assert set(by_id) == {"bad", "few"}
    assert by_id["few"].keypoint_index.tolist() == [1, 2]
    np.testing.assert_array_equal(by_id["few"].pixels, few.xy[[1, 2]])
    assert by_id["few"].confidence == pytest.approx(0.8)
    assert by_id["bad"].keypoint_index.tolist() == [0, 1, 2, 3]
    np.testing.assert_allclose(by_id["bad"].sigma_px, 2.0)


@pytest.mark.parametrize("camera_index", [0, 1])
def test_one_cameras_set_the_detector_names_another_type_is_solved_as_its_tracks_type(rig, rng, camera_index):
    """A parked F/A-18 seen by one camera whose detector calls it an E-2, seeded by a track sure it
    is an F/A-18: its pose is the F/A-18 model's solve at the true pose (within 0.1 m and 0.5°:
    0.8 px noise over a dozen keypoints), not the E-2 model's metres off along the aircraft, which
    the track would take as a jump."""
    truth = DeckPose("AC0", "fa18", 150.0, 10.0, 30.0, wings="folded")
    views = observed_sets(rig, rng, [truth])
    assert len(views) > camera_index
    view = views[camera_index]
    named_e2 = [Keypoints(view.camera, "e2", view.xy, view.confidence * 0.7, f"{view.camera}#0")]
    (prior,) = predicted([truth], rng, error_m=0.05, error_deg=0.2)
    cameras = {c.name: c for c in rig}
    (as_e2,), _ = solve_keypoint_sets(named_e2, cameras, priors=[replace(prior, class_name="e2")])
    assert math.hypot(as_e2.x - truth.x, as_e2.y - truth.y) > 0.5  # the premise: the E-2 model misfits
    (fused,), (camera_pose,) = solve_keypoint_sets(named_e2, cameras, priors=[prior])
    assert camera_pose.class_name == "e2" and camera_pose.track_seed == prior.id
    assert fused.class_name == "fa18"
    assert math.hypot(fused.x - truth.x, fused.y - truth.y) < 0.1
    assert abs(fused.yaw_deg - truth.yaw_deg) < 0.5
    assert [name for name, _ in fused.type_evidence.votes] == ["e2"]


@pytest.mark.parametrize("seed", [0, 1, 2, 4, 5])
def test_a_new_aircraft_is_the_type_whose_fit_explains_its_keypoints_not_the_one_keeping_more(rig, seed):
    """A folded F/A-18 no track seeds, seen by one camera in 7 keypoints, two of them misplaced
    (a heatmap's wrong peak, ~25 px off): its own model rejects those two and fits the other five
    to about the 1 px noise, while a rival type's solve keeps six or seven at tens of pixels RMS.
    The fused pose is the F/A-18 at its true pose (within 0.3 m: five keypoints of one camera),
    not the rival that kept more keypoints."""
    rng = np.random.default_rng(seed)
    x, y, yaw = rng.uniform(60, 200), rng.uniform(-25, 30), rng.uniform(-180, 180)
    model = load_aircraft("fa18").points("folded")
    views = observe_keypoints(rig, model, x, y, math.radians(yaw), noise_px=1.0, rng=rng, min_visible=6)
    view = max(views, key=lambda o: np.count_nonzero(o.weights))
    kept = rng.choice(np.flatnonzero(view.weights > 0), size=7, replace=False)
    pixels, confidence = np.nan_to_num(view.pixels), np.zeros(len(view.weights))
    confidence[kept] = 0.8
    pixels[kept[:2]] += rng.normal(0.0, 25.0, size=(2, 2))
    sets = [Keypoints(view.camera.name, "fa18", pixels, confidence, f"{view.camera.name}#0")]
    (fused,), _ = solve_keypoint_sets(sets, {c.name: c for c in rig}, priors=[])
    fits = {fit.class_name: fit for fit in fused.type_evidence.fits}
    assert set(fits) == {"e2", "fa18", "mh60"}
    # the situation: a rival kept more keypoints than the true type, at a far larger RMS
    assert max(fits["e2"].n_inliers, fits["mh60"].n_inliers) > fits["fa18"].n_inliers
    assert fits["fa18"].rms_px < 2.0 < 10.0 < min(fits["e2"].rms_px, fits["mh60"].rms_px)
    assert fused.class_name == "fa18"
    assert math.hypot(fused.x - x, fused.y - y) < 0.3
