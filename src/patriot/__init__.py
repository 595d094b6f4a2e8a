"""PATRIOT: flight-deck asset tracking from the ship's cameras.

Data flows frames → detections → keypoints → poses → tracks → board; the sub-packages follow it:
``assets`` (deck, rigs, aircraft models as data), ``geometry`` (cameras, calibration, pose solvers),
``synth`` (renderer and datasets), ``pipelines``, ``tracking``, ``board``, ``evaluation``.
"""

__version__ = "0.1.0"
