"""The records passed between stages: frames → detections → keypoints → poses → tracks → board.

Units: pixels for image quantities, metres and degrees on the deck (radians only inside code).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import KW_ONLY, dataclass, field
from typing import TYPE_CHECKING, Any, Literal, get_args, overload

import numpy as np

from patriot.errors import PatriotError

if TYPE_CHECKING:
    from patriot.assets import Wings


def _wrap(angle: float | np.ndarray, half_turn: float) -> float | np.ndarray:
    """``angle`` wrapped to (−half_turn, half_turn]: a float for a scalar, an array for an array.
    Written out because no library wraps to this half-open range (``math.remainder`` and
    ``np.angle(np.exp(1j * a))`` keep −180° as it is, the latter with rounding error too)."""
    turn = 2.0 * half_turn
    if np.ndim(angle) == 0:
        wrapped = math.fmod(float(angle) + half_turn, turn)  # (−turn, turn)
        return (wrapped + turn if wrapped <= 0.0 else wrapped) - half_turn
    wrapped = np.mod(np.asarray(angle, dtype=float) + half_turn, turn)  # [0, turn)
    return np.where(wrapped <= 0.0, wrapped + turn, wrapped) - half_turn


@overload
def wrap_deg(angle: float) -> float: ...
@overload
def wrap_deg(angle: np.ndarray) -> np.ndarray: ...
def wrap_deg(angle: float | np.ndarray) -> float | np.ndarray:
    """Angle(s) in degrees wrapped to (−180, 180], element-wise for an array."""
    return _wrap(angle, 180.0)


@overload
def wrap_rad(angle: float) -> float: ...
@overload
def wrap_rad(angle: np.ndarray) -> np.ndarray: ...
def wrap_rad(angle: float | np.ndarray) -> float | np.ndarray:
    """Angle(s) in radians wrapped to (−π, π], element-wise for an array."""
    return _wrap(angle, math.pi)


@dataclass
class Detections:
    """Objects found in one camera image.

    boxes: (n, 4) float, [x0, y0, x1, y1] in pixels; confidence: (n,) in [0, 1];
    class_names: n class names (``"fa18"``, ``"person"``, ...).
    """

    camera: str
    boxes: np.ndarray
    confidence: np.ndarray
    class_names: list[str]

    def __post_init__(self) -> None:
        self.boxes = np.asarray(self.boxes, dtype=float).reshape(-1, 4)
        self.confidence = np.asarray(self.confidence, dtype=float).reshape(-1)
        if not (len(self.boxes) == len(self.confidence) == len(self.class_names)):
            raise ValueError("Detections: boxes, confidence and class_names differ in length")

    def __len__(self) -> int:
        return len(self.boxes)

    def __getitem__(self, mask: np.ndarray) -> Detections:
        index = np.flatnonzero(np.asarray(mask)) if np.asarray(mask).dtype == bool else np.asarray(mask)
        return Detections(
            self.camera, self.boxes[index], self.confidence[index], [self.class_names[i] for i in index]
        )


@dataclass
class Keypoints:
    """The keypoints of one asset in one camera image.

    xy: (k, 2) pixel coordinates (SPEC 1 pixel convention); confidence: (k,) in [0, 1], 0 for a
    keypoint that was not found. ``asset_id`` is the truth id (oracle) or a detection index.
    """

    camera: str
    class_name: str
    xy: np.ndarray
    confidence: np.ndarray
    asset_id: str | None = None
    box: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.xy = np.asarray(self.xy, dtype=float).reshape(-1, 2)
        self.confidence = np.asarray(self.confidence, dtype=float).reshape(-1)
        if len(self.xy) != len(self.confidence):
            raise ValueError("Keypoints: xy and confidence differ in length")


@dataclass(frozen=True)
class TypeFit:
    """How well one aircraft type's keypoint model fitted one aircraft's keypoints at one time step.

    ``class_name``: the type tried; ``wings``: the wing model that fitted better; ``residuals_px``:
    the reprojection error (pixels) of every keypoint the solve used, all cameras, in order (the
    same keypoints for every type tried on one aircraft); ``rms_px``: RMS over the inliers;
    ``n_inliers``: keypoints not rejected as outliers; ``pose``: the type's solved deck pose
    (x m, y m, yaw deg; None: not kept), where the outline comparison starts that type's fit.
    """

    class_name: str
    wings: str
    residuals_px: tuple[float, ...]
    rms_px: float
    n_inliers: int
    pose: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class OutlineTypeFit:
    """How well one aircraft type's mesh outline fitted one aircraft's image edges at one time step
    (:mod:`patriot.pipelines.outline_types`: every type compared is fitted from the same start,
    in the same cameras, with the same occluders).

    ``class_name``: the type tried; ``wings``: its wing model; ``searched``: outline points
    searched for an edge, all cameras (one per silhouette pixel); ``inliers``: those within 1 px of
    an edge after the fit; ``median_px``: median point-to-edge distance over the points that found
    an edge (px; inf where none did); ``log_likelihood``: the type's robust log-likelihood
    relative to the best type compared (nats, in ``[−cap, 0]``, 0 for the best), as the type
    belief weighs it.
    """

    class_name: str
    wings: str
    searched: int
    inliers: int
    median_px: float
    log_likelihood: float


@dataclass(frozen=True)
class TypeEvidence:
    """What one fused aircraft pose says about the aircraft's type, for the tracker's type belief
    (:mod:`patriot.tracking.type_belief`).

    ``votes``: (class, confidence) of each camera's detection of it, the class the detector named
    (sets cropped where a track predicted the aircraft, which carry the track's class, are left
    out); ``fits``: one :class:`TypeFit` per type the solver fitted (empty: no types compared);
    ``outline_fits``: one :class:`OutlineTypeFit` per type whose outline was fitted to the images
    (empty: no outlines compared); ``unexplained``: the pose is a new aircraft that one camera's
    keypoints alone say is there, and no type's fit explains them under the networks' keypoint
    noise (:mod:`patriot.pipelines.solving`, step 5): the tracker starts no track from it.
    """

    votes: tuple[tuple[str, float], ...] = ()
    fits: tuple[TypeFit, ...] = ()
    outline_fits: tuple[OutlineTypeFit, ...] = ()
    unexplained: bool = False


#: A person's ``role`` (SPEC 3) when no jersey colour could be read: from one frame or voted on a track.
UNKNOWN_ROLE = "unknown"


#: The SPEC 3 optional asset fields a :class:`DeckPose` carries, in the order a poses record writes them.
SPEC_POSE_FIELDS = (
    "state",
    "predicted",
    "last_seen_t",
    "age_s",
    "stationary",
    "side_number",
    "wings",
    "type_confidence",
    "wings_confidence",
    "role",
    "airframe",
)


@dataclass
class DeckPose:
    """One asset's pose on the deck (SPEC 1): reference point (x, y) in metres, yaw in degrees.

    ``yaw_deg`` is None when the pipeline cannot tell the heading (e.g. a person).
    ``covariance`` is the optional (3, 3) covariance of (x [m], y [m], yaw [rad]).
    ``type_evidence``: what a keypoint pipeline measured about an aircraft's type (None: only
    ``class_name`` at ``confidence``); not written to poses files.

    SPEC 3 optional fields (written by :meth:`to_json` when not None, in :data:`SPEC_POSE_FIELDS`
    order; None: not known or not a track):

    - ``state``: a track's state (one of :data:`TRACK_STATES`); ``predicted``: its pose at this
      time is a prediction (no measurement); ``last_seen_t`` [s]: its last measurement's time;
      ``age_s`` [s]: since it was born; ``stationary``: its filter's parked flag;
    - ``side_number``: an operator's label of an aircraft;
    - ``wings``: an aircraft's wing state, ``"spread"`` or ``"folded"``;
    - ``type_confidence``, ``wings_confidence``: a track's probability of ``class_name`` and of
      ``wings``, in [0, 1];
    - ``role``: a person's jersey colour (:data:`UNKNOWN_ROLE` when none was read);
    - ``airframe``: in a render's truth, how the aircraft's airframe departs from its type's
      nominal model (:meth:`patriot.synth.meshes.airframe.Airframe.record`; None: nominal).

    ``other``: the fields of a poses file's asset that none of the above names, kept as read
    (:meth:`from_json`) and written back after them; empty for every pose a stage makes.

    Stage-internal fields (never written to a file; their defaults where a stage did not set them):

    - one camera's estimate: ``camera`` (the camera it came from), ``box`` ([x0, y0, x1, y1] px
      of its detection), ``role_share`` (the share in [0, 1] of the jersey pixels that read
      ``role``), ``edges_seen`` (a vehicle box's (left, top, right, bottom) edges that are its
      body's ends, not the image's), ``edge_sigma_px`` (σ of those edges, px), ``track_seed``
      (the id of the track whose prediction seeded the keypoint set);
    - a fused pose: ``cameras`` and ``member_ids``, the camera and id of each estimate fused,
      in order; ``rms_px``: the keypoint solve's reprojection RMS (px); ``birth_evidence``: a
      fused person's log-likelihood ratio, person against clutter, of its time step (nats,
      :mod:`patriot.pipelines.person_evidence`);
    - a vehicle's heading: ``yaw_axis`` (``yaw_deg`` is an axis, known modulo 180°),
      ``axis_sigma_deg`` (its σ, degrees), ``axis_rival_gap`` (how much more the best rival
      axis costs, χ²; None: no rival), ``axis_deg`` (the tracker's copy of the axis, degrees,
      with ``yaw_deg`` None), ``front_evidence`` (how strongly the outline fit tells that the end
      ``yaw_deg`` points to is the front: the margin of its inlier fraction over the reversed
      fit's; None: a named front without a measure of its strength);
    - outline refinement: ``outline_px`` (RMS point-to-edge distance, px), ``outline_median_px``
      (their median, px), ``outline_points`` (outline points fitted), ``outline`` (``"cut"``: the
      time budget stopped the search after some fits, ``"unrefined"``: before any, ``"mismatch"``:
      the fit was of the wrong shape and the keypoint pose stands), ``heading_contested`` (fits too weak to overrule
      the track's prediction: ``yaw_deg`` dropped), ``outline_share`` (the outline fit's weight in
      the yaw where it was combined with the keypoint pose by information, in [0, 1]; 1: the
      fit stands alone; :mod:`patriot.pipelines.outline_trust`), ``outline_scales`` (the model's
      (length, span) scales fitted with the pose where the airframe was found off its model;
      None: the model's own scales);
    - a track's prediction: ``type_candidates`` (the types for the solver to fit, most probable
      first; None: sure of ``class_name``).
    """

    id: str
    class_name: str
    x: float
    y: float
    yaw_deg: float | None
    confidence: float = 1.0
    covariance: np.ndarray | None = None
    _: KW_ONLY
    type_evidence: TypeEvidence | None = None
    # SPEC 3 fields
    state: str | None = None
    predicted: bool | None = None
    last_seen_t: float | None = None
    age_s: float | None = None
    stationary: bool | None = None
    side_number: str | None = None
    wings: str | None = None
    type_confidence: float | None = None
    wings_confidence: float | None = None
    role: str | None = None
    airframe: Mapping[str, Any] | None = None
    other: Mapping[str, Any] = field(default_factory=dict)
    # one camera's estimate
    camera: str | None = None
    box: tuple[float, float, float, float] | None = None
    role_share: float | None = None
    edges_seen: tuple[bool, bool, bool, bool] | None = None
    edge_sigma_px: float | None = None
    track_seed: str | None = None
    # a fused pose
    cameras: tuple[str | None, ...] = ()
    member_ids: tuple[str, ...] = ()
    rms_px: float | None = None
    birth_evidence: float | None = None
    # a vehicle's heading axis
    yaw_axis: bool = False
    axis_sigma_deg: float | None = None
    axis_rival_gap: float | None = None
    axis_deg: float | None = None
    front_evidence: float | None = None
    # outline refinement
    outline_px: float | None = None
    outline_median_px: float | None = None
    outline_points: int | None = None
    outline: str | None = None
    heading_contested: bool = False
    outline_share: float | None = None
    outline_scales: tuple[float, float] | None = None
    # a track's prediction
    type_candidates: tuple[str, ...] | None = None

    def bare(self) -> DeckPose:
        """The pose alone: id, class, x, y, yaw, confidence and covariance, nothing else."""
        return DeckPose(
            self.id, self.class_name, self.x, self.y, self.yaw_deg, self.confidence, self.covariance
        )

    def to_json(self) -> dict[str, Any]:
        """The SPEC 3 asset: the pose, then the SPEC fields set, then :attr:`other`."""
        record: dict[str, Any] = {
            "id": self.id,
            "class": self.class_name,
            "x": round(float(self.x), 4),
            "y": round(float(self.y), 4),
            "yaw_deg": None if self.yaw_deg is None else round(wrap_deg(float(self.yaw_deg)), 4),
            "confidence": round(float(self.confidence), 4),
        }
        for name in SPEC_POSE_FIELDS:
            value = getattr(self, name)
            if value is not None:
                record[name] = value
        record.update(self.other)
        return record

    @classmethod
    def from_json(cls, data: dict[str, Any], where: str = "pose") -> DeckPose:
        """A SPEC 3 asset read back: the SPEC fields typed, any other field kept in ``other``."""
        try:
            yaw = data["yaw_deg"]
            spec = {name: _SPEC_READERS[name](data[name]) for name in SPEC_POSE_FIELDS if name in data}
            return cls(
                id=str(data["id"]),
                class_name=str(data["class"]),
                x=float(data["x"]),
                y=float(data["y"]),
                yaw_deg=None if yaw is None else float(yaw),
                confidence=float(data.get("confidence", 1.0)),
                other={k: v for k, v in data.items() if k not in _JSON_KNOWN},
                **spec,
            )
        except KeyError as exc:
            raise PatriotError(f"{where}: missing field {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise PatriotError(f"{where}: bad value ({exc})") from None


def _optional(kind: Callable[[Any], Any]) -> Callable[[Any], Any]:
    return lambda value: None if value is None else kind(value)


def _flag(value: Any) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"{value!r} is not true or false")
    return value


_SPEC_READERS: dict[str, Callable[[Any], Any]] = {
    "state": _optional(str),
    "predicted": _optional(_flag),
    "last_seen_t": _optional(float),
    "age_s": _optional(float),
    "stationary": _optional(_flag),
    "side_number": _optional(str),
    "wings": _optional(str),
    "type_confidence": _optional(float),
    "wings_confidence": _optional(float),
    "role": _optional(str),
    "airframe": _optional(dict),
}
_JSON_KNOWN = {"id", "class", "x", "y", "yaw_deg", "confidence", *SPEC_POSE_FIELDS}


@dataclass
class PosesRecord:
    """One line of a poses file (SPEC 3): every asset's pose at one frame."""

    frame: int
    t: float
    camera: str | None
    assets: list[DeckPose]

    def to_json(self) -> dict[str, Any]:
        return {
            "frame": int(self.frame),
            "t": round(float(self.t), 6),
            "camera": self.camera,
            "assets": [pose.to_json() for pose in self.assets],
        }

    @classmethod
    def from_json(cls, data: dict[str, Any], where: str = "poses") -> PosesRecord:
        try:
            return cls(
                frame=int(data["frame"]),
                t=float(data["t"]),
                camera=data.get("camera"),
                assets=[DeckPose.from_json(a, f"{where}: asset {i}") for i, a in enumerate(data["assets"])],
            )
        except KeyError as exc:
            raise PatriotError(f"{where}: missing field {exc.args[0]!r}") from None
        except (TypeError, ValueError) as exc:
            raise PatriotError(f"{where}: bad value ({exc})") from None


TrackState = Literal["tentative", "confirmed", "coasting"]
"""A track's place in its lifecycle (:class:`Track`)."""
TRACK_STATES: tuple[TrackState, ...] = get_args(TrackState)


@dataclass
class Track:
    """One asset followed over time on the deck: a snapshot of the tracker's state for it.

    ``x``, ``y`` in metres and ``yaw_deg`` in degrees (None while the heading is unknown, e.g. a
    person) are the filtered pose at ``t``; ``velocity`` is (vx [m/s], vy [m/s], yaw rate [deg/s]);
    ``covariance`` the (3, 3) covariance of (x [m], y [m], yaw [rad]) (``[2, 2]`` is ``inf`` when the
    heading is unknown). ``state`` is one of :data:`TRACK_STATES`: ``"tentative"`` until confirmed,
    ``"confirmed"`` while measured, ``"coasting"`` while confirmed but unseen (the pose is predicted).
    ``hits`` counts the measurements used; ``stationary`` is the filter's parked flag.
    ``side_number``: the aircraft's side number, as an operator gave it (None: not given).
    ``wings``: the most probable wing state (None: not an aircraft, or none measured yet).
    ``type_confidence``: the tracker's probability that ``class_name`` is the aircraft's type;
    ``wings_confidence``: its probability of ``wings`` (None where not tracked).
    """

    id: str
    class_name: str
    state: TrackState
    t: float
    x: float
    y: float
    yaw_deg: float | None
    velocity: np.ndarray
    covariance: np.ndarray
    confidence: float
    born_t: float
    last_seen_t: float
    hits: int
    stationary: bool = False
    side_number: str | None = None
    wings: Wings | None = None
    type_confidence: float | None = None
    wings_confidence: float | None = None

    def __post_init__(self) -> None:
        if self.state not in TRACK_STATES:
            raise ValueError(f"Track {self.id}: state {self.state!r} is not one of {TRACK_STATES}")
        self.velocity = np.asarray(self.velocity, dtype=float).reshape(3)
        self.covariance = np.asarray(self.covariance, dtype=float).reshape(3, 3)

    @property
    def predicted(self) -> bool:
        """True when the pose at ``t`` is a prediction (no measurement at this time)."""
        return self.last_seen_t < self.t

    def to_pose(self) -> DeckPose:
        """The track as a :class:`DeckPose` (id = track id) with the SPEC track fields set."""
        return DeckPose(
            id=self.id,
            class_name=self.class_name,
            x=self.x,
            y=self.y,
            yaw_deg=None if self.yaw_deg is None else wrap_deg(self.yaw_deg),
            confidence=self.confidence,
            covariance=self.covariance.copy(),
            state=self.state,
            predicted=self.predicted,
            last_seen_t=round(float(self.last_seen_t), 6),
            age_s=round(float(self.t - self.born_t), 6),
            stationary=bool(self.stationary),
            side_number=self.side_number,
            wings=self.wings,
            type_confidence=None if self.type_confidence is None else round(float(self.type_confidence), 4),
            wings_confidence=None
            if self.wings_confidence is None
            else round(float(self.wings_confidence), 4),
        )
