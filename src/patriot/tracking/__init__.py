"""Multi-camera fusion and the deck tracker: per-camera poses → fused poses → tracks with stable ids.

- :mod:`~patriot.tracking.fusion`: ``cluster_camera_poses``, ``fuse_cluster``, ``fuse_camera_poses``
- :mod:`~patriot.tracking.filters`: the per-asset Kalman filter (filterpy) with a parked mode
- :mod:`~patriot.tracking.kinematic`: ``KinematicPoseFilter``, the unicycle (heading = direction
  of travel) extended Kalman filter for aircraft, with the same rules
- :mod:`~patriot.tracking.association`: gated costs and the Hungarian assignment
- :mod:`~patriot.tracking.tracker`: ``DeckTracker``; its rules ``TrackerConfig``
  (:mod:`~patriot.tracking.tracker_config`), its record of each track ``TrackEntry``
  (:mod:`~patriot.tracking.track_entry`) and the one-airframe-one-aircraft rules
  (:mod:`~patriot.tracking.one_airframe`)
- :mod:`~patriot.tracking.corrections`: ``Correction`` (an operator's place, move, remove, merge or
  undo from the board) and what ``DeckTracker.apply_correction`` keeps of it for later steps
- :mod:`~patriot.tracking.metrics`: ``tracking_metrics`` (MOTA, IDF1, ID switches via py-motmetrics)
"""

from patriot.tracking.filters import ConstantVelocityPoseFilter, FilterConfig, PoseFilter
from patriot.tracking.fusion import cluster_camera_poses, fuse_camera_poses, fuse_cluster
from patriot.tracking.kinematic import KinematicPoseFilter
from patriot.tracking.measurements import PoseMeasurement
from patriot.tracking.tracker import DeckTracker, TrackerConfig

__all__ = [
    "ConstantVelocityPoseFilter",
    "DeckTracker",
    "FilterConfig",
    "KinematicPoseFilter",
    "PoseFilter",
    "PoseMeasurement",
    "TrackerConfig",
    "cluster_camera_poses",
    "fuse_camera_poses",
    "fuse_cluster",
]
