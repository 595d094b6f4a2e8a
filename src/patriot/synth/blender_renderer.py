"""The photoreal renderer (optional): Blender Cycles through the ``bpy`` module, on the CPU.

It takes the same :class:`~patriot.synth.scene.Scene` as the default OpenGL back end
(:mod:`patriot.synth.gl_renderer`) and returns the same :class:`RenderOutput`, so
:class:`~patriot.synth.labeller.FrameLabeller` labels its images unchanged: colour (path traced,
``samples`` per pixel, then OpenImageDenoise), the Z pass as camera-frame z in metres (+inf where
no surface) and the object-index pass as the instance id (each object's ``pass_index``).

Install it with ``pip install --no-deps bpy==4.5.15`` (the ``photoreal`` extra; the last bpy
wheels for Python 3.11, about 370 MB; ``--no-deps`` because bpy declares numpy<2, yet it renders
with the project's numpy 2). A 1920×1080 frame takes roughly 17–36 s on two idle cores (2 min 50 s
on this shared machine under a load of 3–6), so it is for validation and a photoreal subset, not
bulk data. ``bpy`` holds one Blender session per
process: use one BlenderRenderer at a time.

The camera is the project's camera model exactly (SPEC 1,
:func:`patriot.synth.blender_camera.blender_camera`): the focal length sets the lens with a horizontal sensor fit, fx ≠ fy becomes a pixel aspect ratio, the
principal point becomes the lens shift, and the OpenCV camera axes (+z forward, +y down) turn into
Blender's (−z forward, +y up). Blender has no skew and no lens distortion; a camera with either is
rendered through a zero-skew pinhole with a margin at twice the resolution and remapped with
``cv2.remap`` (colour bilinear, depth and id nearest), as the OpenGL back end does for distortion.

Depth and object index come from Cycles' first sample in each pixel, which lands at (or within a
hair of) the pixel centre: on the test views the id images equal the OpenGL back end's pixel for
pixel (96×54 and 480×270) and depth agrees to 2·10⁻⁴. ``exact_passes=True`` renders them again in
a one-sample pass with a 0.01 px filter, for a pixel filter wide enough to matter.

Its materials differ from the OpenGL ones where real decks and airframes do: the paint is
weathered (blotchy grime and uneven gloss), the non-skid holds puddles (glossy patches, more of
the deck glossy when wet), the canopies are a mirror-like glass.

Not carried over from the OpenGL shading: haze (fog), the deck's wet reflections of the sky beyond
a glossier material, and the sea's ripple normal map (a noise bump stands in).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from patriot.assets import load_deck
from patriot.errors import PatriotError
from patriot.geometry.camera import Camera
from patriot.synth.blender_camera import BlenderCamera, blender_camera, pinhole_remap
from patriot.synth.gl_renderer import RenderOutput
from patriot.synth.meshes import Mesh, asset_mesh
from patriot.synth.meshes.primitives import DECK, GLASS, PAINT, PLAIN, SEA
from patriot.synth.meshes.ship import deck_mesh, island_mesh, markings_mesh, sea_mesh
from patriot.synth.scene import Scene, lighting

# bpy 4.5.15 declares numpy<2 but renders with numpy 2 (tested: 2.4.6), so pip must not resolve its deps
INSTALL_HINT = "pip install --no-deps bpy==4.5.15 (the photoreal extra; see docs/rendering.md)"
BACKGROUND_DEPTH = 1e9  # Cycles writes 1e10 into the Z pass where a ray hits nothing
# Principled BSDF (roughness, specular IOR level) per material code of the meshes
_SURFACES = {
    PLAIN: (0.6, 0.5),
    PAINT: (0.45, 0.5),
    DECK: (0.9, 0.3),
    SEA: (0.08, 0.5),
    GLASS: (0.05, 1.0),
}
# noise bump per material code: (noise scale [1/m], bump strength)
_BUMPS = {SEA: (0.3, 0.6), DECK: (4.0, 0.05)}


def bpy_available() -> bool:
    """Whether ``import bpy`` would work (without importing it)."""
    import importlib.util

    return importlib.util.find_spec("bpy") is not None


# ------------------------------------------------------------------------------------------ meshes


def srgb_to_linear(srgb: np.ndarray) -> np.ndarray:
    """The sRGB transfer function inverted (IEC 61966-2-1), elementwise on values in [0, 1]."""
    srgb = np.clip(np.asarray(srgb, dtype=np.float64), 0.0, 1.0)
    return np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)


def linear_to_srgb8(linear: np.ndarray) -> np.ndarray:
    """Linear light → 8-bit sRGB (IEC 61966-2-1), clipped."""
    linear = np.clip(np.asarray(linear, dtype=np.float64), 0.0, 1.0)
    srgb = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1 / 2.4) - 0.055)
    return np.round(srgb * 255.0).astype(np.uint8)


def ship_mesh(key: tuple[Any, ...], deck_name: str) -> Mesh:
    """The mesh of an instance's ``mesh_key``: the ship's parts from the deck file, assets by class."""
    builders = {
        ("sea",): sea_mesh,
        ("deck",): lambda: deck_mesh(load_deck(deck_name)),
        ("markings",): lambda: markings_mesh(load_deck(deck_name)),
        ("island",): lambda: island_mesh(load_deck(deck_name)),
    }
    if key in builders:
        return builders[key]()
    return asset_mesh(*key)


@contextlib.contextmanager
def _quiet(fds: tuple[int, ...] = (1,)) -> Iterator[None]:
    """Silence Blender's C-level prints (render progress on stdout) on the given file descriptors."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(fd) for fd in fds]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        for fd in fds:
            os.dup2(null, fd)
        yield
    finally:
        for fd, copy in zip(fds, saved, strict=True):
            os.dup2(copy, fd)
            os.close(copy)
        os.close(null)


def _import_bpy() -> Any:
    try:
        with _quiet((1, 2)):  # "Unable to initialise audio" and numpy notices on import
            import bpy
    except ImportError as exc:  # not installed, or its libraries missing: say which, in one line
        reason = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise PatriotError(f"the blender renderer needs bpy ({reason}): {INSTALL_HINT}") from None
    return bpy


# ---------------------------------------------------------------------------------------- renderer


class BlenderRenderer:
    """Render :class:`Scene` s through :class:`Camera` s with Blender Cycles on the CPU.

    samples: path-traced samples per pixel (then OpenImageDenoise when ``denoise``); threads: CPU
    threads (None: all); exact_passes: depth and ids from a second pass at the pixel centres
    (about 5 % more time); pixel_filter_px: Cycles' Blackman-Harris filter width.

    >>> with BlenderRenderer(samples=16) as renderer:      # doctest: +SKIP
    ...     renderer.prepare(scene); out = renderer.render(camera)
    """

    _live: BlenderRenderer | None = None  # the one renderer that owns the Blender session

    def __init__(
        self,
        deck: str = "nimitz",
        samples: int = 16,
        denoise: bool = True,
        threads: int | None = None,
        exact_passes: bool = False,
        pixel_filter_px: float = 1.5,
    ) -> None:
        if BlenderRenderer._live is not None:
            raise PatriotError(
                "only one BlenderRenderer at a time: bpy holds one Blender session per process "
                "(release() the other first)"
            )
        self.bpy = _import_bpy()
        self.deck = deck
        self.samples, self.denoise, self.exact_passes = samples, denoise, exact_passes
        self.pixel_filter_px = pixel_filter_px
        self._extra_meshes: dict[tuple[Any, ...], Mesh] = {}
        self._datablocks: dict[tuple[Any, ...], Any] = {}
        self._scene: Scene | None = None
        self._tmp = tempfile.TemporaryDirectory(prefix="patriot-blender-")
        bpy = self.bpy
        with _quiet():
            bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = bpy.context.scene
        scene.render.engine = "CYCLES"
        scene.cycles.device = "CPU"
        scene.cycles.seed = 0
        scene.cycles.use_adaptive_sampling = True
        scene.cycles.max_bounces = 3
        scene.cycles.caustics_reflective = scene.cycles.caustics_refractive = False
        scene.cycles.adaptive_threshold = 0.05
        scene.render.use_persistent_data = True  # keep the synced scene and BVH between renders
        scene.render.resolution_percentage = 100
        scene.render.film_transparent = False
        scene.view_settings.view_transform = "Standard"
        if threads:
            scene.render.threads_mode = "FIXED"
            scene.render.threads = threads
        layer = scene.view_layers[0]
        layer.use_pass_z = True
        layer.use_pass_object_index = True
        self._materials = {
            code: self._material(code, roughness, specular)
            for code, (roughness, specular) in _SURFACES.items()
        }
        self._output_node = self._compositor()
        camera_data = bpy.data.cameras.new("patriot_camera")
        self._camera = bpy.data.objects.new("patriot_camera", camera_data)
        scene.collection.objects.link(self._camera)
        scene.camera = self._camera
        sun = bpy.data.lights.new("sun", type="SUN")
        self._sun = bpy.data.objects.new("sun", sun)
        scene.collection.objects.link(self._sun)
        self._world()
        BlenderRenderer._live = self

    # ------------------------------------------------------------------------------------ resources

    def register_mesh(self, key: tuple[Any, ...], mesh: Mesh) -> None:
        """Make ``mesh`` drawable as ``Instance(mesh_key=key, ...)`` (markers, new equipment)."""
        self._extra_meshes[key] = mesh
        for cached in [k for k in self._datablocks if k[0] == key]:
            self.bpy.data.meshes.remove(self._datablocks.pop(cached))

    def mesh(self, key: tuple[Any, ...]) -> Mesh:
        """The mesh of an instance's ``mesh_key`` (ship parts from the deck file, assets by class)."""
        return self._extra_meshes[key] if key in self._extra_meshes else ship_mesh(key, self.deck)

    def _material(self, code: float, roughness: float, specular: float) -> Any:
        """A Principled BSDF whose base colour is the mesh's (linear) vertex colour attribute."""
        material = self.bpy.data.materials.new(f"patriot_{int(code)}")
        material.use_nodes = True
        nodes = material.node_tree.nodes
        bsdf = nodes["Principled BSDF"]
        colour = nodes.new("ShaderNodeAttribute")
        colour.attribute_name = "colour"
        material.node_tree.links.new(colour.outputs["Color"], bsdf.inputs["Base Color"])
        bsdf.inputs["Roughness"].default_value = roughness
        bsdf.inputs["Specular IOR Level"].default_value = specular
        if code == SEA:
            bsdf.inputs["IOR"].default_value = 1.33
        if code == PAINT:
            self._weather_paint(material, colour, bsdf)
        if code == DECK:
            self._wet_patches(material, bsdf)
        if code in _BUMPS:  # waves on the sea, grain on the non-skid: noise → bump → normal
            scale, strength = _BUMPS[code]
            coordinates = nodes.new("ShaderNodeTexCoord")
            noise = nodes.new("ShaderNodeTexNoise")
            noise.inputs["Scale"].default_value = scale
            noise.inputs["Detail"].default_value = 4.0
            bump = nodes.new("ShaderNodeBump")
            bump.inputs["Strength"].default_value = strength
            links = material.node_tree.links
            links.new(coordinates.outputs["Object"], noise.inputs["Vector"])
            links.new(noise.outputs["Fac"], bump.inputs["Height"])
            links.new(bump.outputs["Normal"], bsdf.inputs["Normal"])
        return material

    def _weather_paint(self, material: Any, colour: Any, bsdf: Any) -> None:
        """Weathered paint: the livery darkened in blotches (grime, touch-up patches: a noise of
        about 0.7 m features mapped to 0.72–1.0 × the colour) and its roughness varying 0.3–0.7
        with a finer noise (worn and fresh patches), both fixed to the object."""
        nodes, links = material.node_tree.nodes, material.node_tree.links
        coordinates = nodes.new("ShaderNodeTexCoord")
        grime = nodes.new("ShaderNodeTexNoise")
        grime.inputs["Scale"].default_value = 1.5
        grime.inputs["Detail"].default_value = 6.0
        shade = nodes.new("ShaderNodeMapRange")
        shade.inputs["To Min"].default_value, shade.inputs["To Max"].default_value = 0.72, 1.0
        shade.inputs["From Min"].default_value, shade.inputs["From Max"].default_value = 0.35, 0.65
        shade.clamp = True
        darken = nodes.new("ShaderNodeVectorMath")
        darken.operation = "SCALE"
        links.new(coordinates.outputs["Object"], grime.inputs["Vector"])
        links.new(grime.outputs["Fac"], shade.inputs["Value"])
        links.new(colour.outputs["Color"], darken.inputs[0])
        links.new(shade.outputs["Result"], darken.inputs["Scale"])
        links.new(darken.outputs["Vector"], bsdf.inputs["Base Color"])
        wear = nodes.new("ShaderNodeTexNoise")
        wear.inputs["Scale"].default_value = 6.0
        rough = nodes.new("ShaderNodeMapRange")
        rough.inputs["To Min"].default_value, rough.inputs["To Max"].default_value = 0.3, 0.7
        links.new(coordinates.outputs["Object"], wear.inputs["Vector"])
        links.new(wear.outputs["Fac"], rough.inputs["Value"])
        links.new(rough.outputs["Result"], bsdf.inputs["Roughness"])

    def _wet_patches(self, material: Any, bsdf: Any) -> None:
        """Standing water on the non-skid: where a coarse noise (features of about 7 m) exceeds
        0.58 the roughness falls from the dry deck's (set per scene in :meth:`prepare`, glossier
        when the environment is wet) to a puddle's 0.06."""
        nodes, links = material.node_tree.nodes, material.node_tree.links
        coordinates = nodes.new("ShaderNodeTexCoord")
        noise = nodes.new("ShaderNodeTexNoise")
        noise.inputs["Scale"].default_value = 0.15
        noise.inputs["Detail"].default_value = 3.0
        mask = nodes.new("ShaderNodeMapRange")
        mask.inputs["From Min"].default_value, mask.inputs["From Max"].default_value = 0.58, 0.62
        mask.clamp = True
        mix = nodes.new("ShaderNodeMix")
        mix.name = "deck_roughness"
        mix.data_type = "FLOAT"
        mix.inputs["B"].default_value = 0.06
        links.new(coordinates.outputs["Object"], noise.inputs["Vector"])
        links.new(noise.outputs["Fac"], mask.inputs["Value"])
        links.new(mask.outputs["Result"], mix.inputs["Factor"])
        links.new(mix.outputs["Result"], bsdf.inputs["Roughness"])

    def _compositor(self) -> Any:
        """Render Layers → one File Output node writing colour, Z and object index as float EXRs."""
        scene = self.bpy.context.scene
        scene.use_nodes = True
        tree = scene.node_tree
        layers = tree.nodes.get("Render Layers") or tree.nodes.new("CompositorNodeRLayers")
        output = tree.nodes.new("CompositorNodeOutputFile")
        output.base_path = self._tmp.name
        output.format.file_format = "OPEN_EXR"
        output.format.color_depth = "32"
        # the node comes with an "Image" slot (file_slots.clear() leaks a block in bpy 4.5)
        for name in ("Depth", "IndexOB"):
            output.file_slots.new(name)
        for name in ("Image", "Depth", "IndexOB"):
            tree.links.new(layers.outputs[name], output.inputs[name])
        return output

    def _world(self) -> None:
        """A world whose colour blends horizon → zenith with the view direction's height."""
        bpy = self.bpy
        world = bpy.data.worlds.new("patriot_sky")
        world.use_nodes = True
        nodes, links = world.node_tree.nodes, world.node_tree.links
        coordinates = nodes.new("ShaderNodeTexCoord")
        split = nodes.new("ShaderNodeSeparateXYZ")
        ramp = nodes.new("ShaderNodeValToRGB")
        links.new(coordinates.outputs["Generated"], split.inputs["Vector"])
        links.new(split.outputs["Z"], ramp.inputs["Fac"])
        links.new(ramp.outputs["Color"], nodes["Background"].inputs["Color"])
        self._sky_ramp = ramp.color_ramp
        bpy.context.scene.world = world

    def _datablock(self, key: tuple[Any, ...], paint: tuple[float, float, float]) -> Any:
        """A Blender mesh of the triangle soup, paint baked into PAINT triangles' colours (linear)."""
        cache_key = (key, tuple(paint))
        if cache_key in self._datablocks:
            return self._datablocks[cache_key]
        mesh = self.mesh(key)
        n = len(mesh.positions)
        colors = np.asarray(mesh.colors, dtype=np.float64).copy()
        painted = mesh.material == PAINT
        colors[painted] *= np.asarray(paint, dtype=np.float64)
        rgba = np.concatenate([srgb_to_linear(colors), np.ones((n, 1))], axis=1)
        data = self.bpy.data.meshes.new("_".join(str(part) for part in key))
        data.vertices.add(n)
        data.vertices.foreach_set("co", mesh.positions.astype(np.float32).ravel())
        data.loops.add(n)
        data.loops.foreach_set("vertex_index", np.arange(n, dtype=np.int32))
        data.polygons.add(n // 3)
        data.polygons.foreach_set("loop_start", np.arange(0, n, 3, dtype=np.int32))
        codes = sorted(_SURFACES)
        for code in codes:
            data.materials.append(self._materials[code])
        slot = np.searchsorted(codes, mesh.material[::3]).astype(np.int32)
        data.polygons.foreach_set("material_index", slot)
        attribute = data.color_attributes.new("colour", "FLOAT_COLOR", "CORNER")
        attribute.data.foreach_set("color", rgba.astype(np.float32).ravel())
        data.update()
        self._datablocks[cache_key] = data
        return data

    def release(self) -> None:
        """Empty the Blender session, remove the temporary files and let another renderer start."""
        if BlenderRenderer._live is not self:
            return
        with _quiet():
            self.bpy.ops.wm.read_factory_settings(use_empty=True)
        self._datablocks.clear()
        self._tmp.cleanup()
        BlenderRenderer._live = None

    def __enter__(self) -> BlenderRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()

    # ------------------------------------------------------------------------------------ rendering

    def prepare(self, scene: Scene) -> None:
        """Place the scene's instances (objects with pass_index = instance id), sun and sky."""
        bpy = self.bpy
        collection = bpy.context.scene.collection
        for obj in list(collection.objects):
            if obj.name.startswith("instance_"):
                bpy.data.objects.remove(obj)
        wanted = {instance.mesh_key for instance in scene.instances}
        for cached in [k for k in self._datablocks if len(k[0]) > 3 and k[0] not in wanted]:
            bpy.data.meshes.remove(self._datablocks.pop(cached))  # a perturbed airframe gone
        for index, instance in enumerate(scene.instances):
            data = self._datablock(instance.mesh_key, instance.paint)
            obj = bpy.data.objects.new(f"instance_{index}", data)
            obj.matrix_world = _matrix(instance.model)
            obj.pass_index = int(instance.instance_id)
            collection.objects.link(obj)
        light = lighting(scene.environment)
        # a sun of irradiance E lights a white diffuse surface to radiance E/π; the GL shader's sun
        # term is base · sun_color · cos, so E = π · sun_color
        peak = float(np.max(light.sun_color))
        self._sun.data.energy = np.pi * peak
        self._sun.data.color = tuple(light.sun_color / peak) if peak > 0 else (1.0, 1.0, 1.0)
        # the GL shadows fade with shadow_soft (overcast); here the sun's disc widens instead
        self._sun.data.angle = np.radians(0.53 + 20.0 * light.shadow_soft)
        self._sun.matrix_world = _matrix(_sun_matrix(light.sun_direction))
        # a wet non-skid deck is glossier (the GL shader's wet sheen)
        deck_roughness = self._materials[DECK].node_tree.nodes["deck_roughness"]
        deck_roughness.inputs["A"].default_value = _SURFACES[DECK][0] * (1.0 - 0.7 * light.wet)
        ramp = self._sky_ramp
        # a world's Generated coordinate is the view direction: z from 0 (horizon) to 1 (zenith)
        ramp.elements[0].position, ramp.elements[1].position = 0.0, 1.0
        ramp.elements[0].color = (*light.horizon_color, 1.0)
        ramp.elements[1].color = (*light.zenith_color, 1.0)
        self._scene = scene

    def render(self, camera: Camera) -> RenderOutput:
        """Colour, depth and instance-id images of the prepared scene seen through ``camera``."""
        if self._scene is None:
            raise RuntimeError("BlenderRenderer.render: call prepare(scene) first")
        if not np.any(camera.dist) and camera.K[0, 1] == 0:
            return self._render_pinhole(camera)
        pinhole, map_x, map_y = pinhole_remap(camera)
        raw = self._render_pinhole(pinhole)
        color = cv2.remap(raw.color, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        depth = cv2.remap(raw.depth, map_x, map_y, cv2.INTER_NEAREST, borderValue=np.inf)
        ids = cv2.remap(raw.instance_id, map_x, map_y, cv2.INTER_NEAREST, borderValue=0)
        return RenderOutput(color, depth, ids)

    def _render_pinhole(self, camera: Camera) -> RenderOutput:
        self._place_camera(blender_camera(camera))
        cycles = self.bpy.context.scene.cycles
        cycles.samples, cycles.use_denoising = self.samples, self.denoise
        cycles.denoiser = "OPENIMAGEDENOISE"
        cycles.filter_width, cycles.max_bounces = self.pixel_filter_px, 3
        color, depth, ids = self._run()
        if self.exact_passes:  # one sample per pixel at its centre, for depth and ids only
            cycles.samples, cycles.use_denoising, cycles.filter_width = 1, False, 0.01
            cycles.max_bounces = 0
            _, depth, ids = self._run()
        depth[depth >= BACKGROUND_DEPTH] = np.inf
        bgr = cv2.cvtColor(linear_to_srgb8(color), cv2.COLOR_RGB2BGR)
        return RenderOutput(bgr, depth.astype(np.float32), np.rint(ids).astype(np.int32))

    def _place_camera(self, params: BlenderCamera) -> None:
        scene, data = self.bpy.context.scene, self._camera.data
        scene.render.resolution_x, scene.render.resolution_y = params.width, params.height
        scene.render.pixel_aspect_x = params.pixel_aspect_x
        scene.render.pixel_aspect_y = params.pixel_aspect_y
        data.sensor_fit = "HORIZONTAL"
        data.sensor_width = params.sensor_width_mm
        data.lens = params.lens_mm
        data.shift_x, data.shift_y = params.shift_x, params.shift_y
        data.clip_start, data.clip_end = 0.1, 100_000.0
        self._camera.matrix_world = _matrix(params.matrix_world)

    def _run(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Render; return linear RGB (H, W, 3), Z (H, W) and object index (H, W), rows top-down."""
        bpy = self.bpy
        folder = Path(self._tmp.name)
        for old in folder.glob("*.exr"):
            old.unlink()
        with _quiet():
            bpy.ops.render.render(write_still=False)
        frame = bpy.context.scene.frame_current
        planes = []
        for name in ("Image", "Depth", "IndexOB"):
            image = bpy.data.images.load(str(folder / f"{name}{frame:04d}.exr"))
            width, height = image.size
            pixels = np.empty(width * height * image.channels, dtype=np.float32)
            image.pixels.foreach_get(pixels)
            bpy.data.images.remove(image)
            planes.append(pixels.reshape(height, width, -1)[::-1])  # Blender's rows run bottom-up
        return planes[0][..., :3].copy(), planes[1][..., 0].copy(), planes[2][..., 0].copy()


def _matrix(matrix: np.ndarray) -> Any:
    from mathutils import Matrix  # ships with bpy

    return Matrix(np.asarray(matrix, dtype=float).tolist())


def _sun_matrix(sun_direction: np.ndarray) -> np.ndarray:
    """(4, 4) rotation whose local +z is ``sun_direction`` (a sun light shines along its −z)."""
    z = np.asarray(sun_direction, dtype=float)
    z = z / np.linalg.norm(z)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    matrix = np.eye(4)
    matrix[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    return matrix
