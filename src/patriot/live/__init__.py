"""Live input: one reader thread per camera that keeps only its newest decoded frame.

:mod:`patriot.live.sources` opens the frames-in side of ``patriot live``: a rendered dataset or a
folder of videos played back as if live, or a sources file naming each camera's stream (RTSP,
HTTP MJPEG, V4L2 or a video file).
"""
