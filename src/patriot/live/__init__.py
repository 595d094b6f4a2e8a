"""The live system: camera readers → time steps → the live loop.

:mod:`~patriot.live.sources` opens SOURCE (a sources file naming each camera's stream, or a
recording played as live) into one reader per camera: :mod:`~patriot.live.readers` (the newest
frame only), :mod:`~patriot.live.playback` and :mod:`~patriot.live.streams`.
:mod:`~patriot.live.steps` assembles a time step from the readers' newest frames,
:mod:`~patriot.live.loop` runs the pipeline on the newest step (:mod:`~patriot.live.warmup` first),
and :mod:`~patriot.live.poses_file` writes the records as they come.
"""
