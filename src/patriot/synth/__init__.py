"""The synthetic flight deck: scenarios, procedural meshes, the OpenGL renderer and dataset writers.

``scenario`` parses scripted scenarios (SPEC 3); ``meshes`` builds the deck, island, aircraft, crew
and tractor from code; ``scene`` turns poses into a renderer-neutral list of instances;
``gl_renderer`` rasterizes them (moderngl, headless EGL) into colour, depth and instance-id images;
``visibility`` and ``coco`` turn those into keypoint labels; ``dataset`` writes a rendered directory.
"""
