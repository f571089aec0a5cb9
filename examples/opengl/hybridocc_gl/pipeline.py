"""The OpenGL pipeline: G-buffer, shadow maps, global pass, SSAO, filter, combination.

Every stage takes host arrays and returns host arrays, so each one can be fed with the
oracle's inputs (stage tests) or with the previous stage's output (the whole frame,
:meth:`Renderer.render`).  On the GPU: hardware rasterization into a float32 MRT G-buffer
(depth, normal, albedo, triangle id) with a GL_DEPTH_COMPONENT32F depth test, depth-only
shadow maps, one layer of a depth texture array per light, drawn and consumed in batches,
and the global pass, its resolve, SSAO, the filter and the combination as fragment shaders.
"""
import contextlib
import hashlib
import time
from dataclasses import dataclass

import moderngl
import numpy as np

from . import glraw, host, shaders
from .context import create_context

#: seeded bugs: name -> (what it does, the layers it touches).  One switch each: pass
#: ``bugs={name}`` to :class:`Renderer` or set HYBRIDOCC_GL_BUG=name.
BUGS = {
    "fill_bottom_right": ("rasterize with the bottom-right fill rule (the image drawn mirrored in x and y)",
                          ("coverage", "triangle_id", "depth", "normal", "albedo", "position", "shadow_maps",
                           "visibility", "global", "ao_raw", "ao", "final")),
    "no_half_pixel": ("reconstruct positions at the pixel corner (col, row) instead of the centre",
                      ("position", "visibility", "global", "ao_raw", "ao", "final")),
    "probe_v_flipped": ("probe row 0 taken as the bottom (v flipped)", ("lights", "visibility", "global", "final")),
    "probe_rotated_y90": ("probe azimuth measured from +X: the probe turned 90 deg about Y",
                          ("lights", "visibility", "global", "final")),
    "no_noise_offset": ("shadow lookup without the noise offset", ("visibility", "global", "final")),
    "noise_not_tiled_per_light": ("every light reads the noise tile at offset (0, 0)",
                                  ("visibility", "global", "final")),
    "bias_halved": ("half the shadow bias", ("visibility", "global", "final")),
    "bias_wrong_normal": ("slope bias from the view-space normal against the world-space light",
                          ("visibility", "global", "final")),
    "ssao_radius_doubled": ("SSAO sphere of twice the radius", ("ao_raw", "ao", "final")),
    "dither_filter_off": ("no edge-aware filter: ao = ao_raw", ("ao", "final")),
    "ao_not_clamped": ("ao_raw = 2 (K - hits) / K without the clamp to 1", ("ao_raw", "ao", "final")),
    "final_global_plus_ao": ("final = global + ao instead of global x ao", ("final",)),
    "no_divide_by_pi": ("global = albedo x sum E c v, the 1/pi of the Lambertian BRDF missing",
                        ("global", "final")),
    "shadow_float16": ("shadow maps kept as float16 (each depth rounded to half precision when stored)",
                       ("shadow_maps", "visibility", "global", "final")),
    "no_face_camera": ("normals not turned towards the camera", ("visibility", "global", "final")),
    "visibility_unweighted": ("visibility weights the lights by mean RGB, not Rec. 709 luminance",
                              ("visibility",)),
    "filter_no_depth_cut": ("the AO filter averages across depth edges", ("ao", "final")),
    # classes of issue 26: conventions a port gets wrong (see BUG_CLASSES)
    "global_fragcoord_corner": ("global pass: pixel = ivec2(gl_FragCoord.xy + 0.5), every read one pixel "
                                "diagonally off", ("visibility", "global", "final")),
    "ssao_fragcoord_corner": ("SSAO: pixel = ivec2(gl_FragCoord.xy + 0.5)", ("ao_raw", "ao", "final")),
    "filter_fragcoord_corner": ("AO filter: pixel = ivec2(gl_FragCoord.xy + 0.5)", ("ao", "final")),
    "combine_fragcoord_corner": ("combination: pixel = ivec2(gl_FragCoord.xy + 0.5)", ("final",)),
    "ssao_sample_uv_half_texel": ("SSAO samples read with texture() at (x, y) + 0.5 texel, nearest filtering: "
                                  "the texel rounded, not floored", ("ao_raw", "ao", "final")),
    "lights_skip_last_of_batch": ("the light loop stops one light short of each batch (b < count - 1)",
                                  ("visibility", "global", "final")),
    "ssao_one_sample_short": ("SSAO loop over K - 1 samples, divided by K", ("ao_raw", "ao", "final")),
    "filter_one_tap_short": ("the AO filter loop stops one tap short in x and y (d < half_width)", ("ao", "final")),
    "accumulate_float16": ("the light loop accumulates into RGBA16F targets (every blended sum rounded to "
                           "half precision)", ("visibility", "global", "final")),
    "shadow_lookup_half_texel": ("shadow lookup texel floor(s + offset + 0.5): texel centres taken at integers",
                                 ("visibility", "global", "final")),
    "shadow_hardware_pcf": ("shadow lookup with GL_LINEAR hardware PCF (sampler2DArrayShadow) instead of the "
                            "nearest texel", ("visibility", "global", "final")),
    "shadow_cull_back_faces": ("shadow pass culls the faces turned away from the light (maps are double-sided)",
                               ("shadow_maps", "visibility", "global", "final")),
    "noise_transposed": ("the noise tile read transposed ([col, row])", ("visibility", "global", "final")),
}

#: the class of each seeded bug (issue 26: a catalogue that grows by classes)
BUG_CLASSES = {
    "fill_bottom_right": "rasterization", "no_half_pixel": "fragment coordinates",
    "probe_v_flipped": "probe conventions", "probe_rotated_y90": "probe conventions",
    "no_noise_offset": "noise addressing", "noise_not_tiled_per_light": "noise addressing",
    "bias_halved": "shadow bias", "bias_wrong_normal": "shadow bias", "ssao_radius_doubled": "parameters",
    "dither_filter_off": "filter", "ao_not_clamped": "formula", "final_global_plus_ao": "formula",
    "no_divide_by_pi": "formula", "shadow_float16": "storage precision", "no_face_camera": "normals",
    "visibility_unweighted": "formula", "filter_no_depth_cut": "filter",
    "global_fragcoord_corner": "fragment coordinates", "ssao_fragcoord_corner": "fragment coordinates",
    "filter_fragcoord_corner": "fragment coordinates", "combine_fragcoord_corner": "fragment coordinates",
    "ssao_sample_uv_half_texel": "fragment coordinates", "lights_skip_last_of_batch": "loop bounds",
    "ssao_one_sample_short": "loop bounds", "filter_one_tap_short": "loop bounds",
    "accumulate_float16": "accumulation precision", "shadow_lookup_half_texel": "shadow-map texels",
    "shadow_hardware_pcf": "shadow-map texels", "shadow_cull_back_faces": "face culling",
    "noise_transposed": "noise addressing",
}

GL_BUGS_IN_SHADERS = {"no_half_pixel", "no_noise_offset", "noise_not_tiled_per_light", "bias_halved",
                      "bias_wrong_normal", "ao_not_clamped", "final_global_plus_ao", "no_divide_by_pi",
                      "no_face_camera", "filter_no_depth_cut", "shadow_float16", "global_fragcoord_corner",
                      "ssao_fragcoord_corner", "filter_fragcoord_corner", "combine_fragcoord_corner",
                      "ssao_sample_uv_half_texel", "lights_skip_last_of_batch", "ssao_one_sample_short",
                      "filter_one_tap_short", "shadow_lookup_half_texel", "shadow_hardware_pcf", "noise_transposed"}


@dataclass
class Inputs:
    """Everything the client reads from an export directory (``hybridocc.load_export``)."""

    vertices: np.ndarray
    indices: np.ndarray
    normals: np.ndarray
    albedo: np.ndarray
    view: np.ndarray
    view_projection: np.ndarray
    view_to_world: np.ndarray
    eye: np.ndarray
    near: float
    far: float
    p00: float
    p11: float
    width: int
    height: int
    light_directions: np.ndarray
    light_irradiance: np.ndarray
    probe_is_default: bool
    shadow_matrices: np.ndarray
    texel_size: np.ndarray
    depth_range: np.ndarray
    resolution: int
    bias_texels: float
    noise_radius: float
    noise: np.ndarray
    shifts: np.ndarray
    kernel: np.ndarray
    rotations: np.ndarray
    taps: np.ndarray
    ssao_radius: float
    ssao_bias: float
    depth_tolerance: float

    @classmethod
    def from_export(cls, exp):
        par = exp.meta["parameters"]
        cam, shadow, ssao = par["camera"], par["shadow"], par["ssao"]
        probe = exp.meta["inputs"]["probe"]
        return cls(
            vertices=exp["scene_vertices"], indices=exp["scene_indices"], normals=exp["scene_normals"],
            albedo=exp["scene_albedo"], view=exp["camera_view"], view_projection=exp["camera_view_projection"],
            view_to_world=exp["camera_view_to_world"], eye=np.array(cam["eye"]), near=cam["near"], far=cam["far"],
            p00=cam["p00"], p11=cam["p11"], width=cam["width"], height=cam["height"],
            light_directions=exp["light_directions"], light_irradiance=exp["light_irradiance"],
            probe_is_default=probe.get("source") == "builtin:default" and probe["shape"] == [256, 512, 3],
            shadow_matrices=exp["shadow_matrices"], texel_size=exp["shadow_texel_size"],
            depth_range=exp["shadow_depth_range"], resolution=shadow["resolution"],
            bias_texels=shadow["bias_texels"], noise_radius=shadow["noise_radius"], noise=exp["noise_texture"],
            shifts=exp["noise_shifts"], kernel=exp["ssao_kernel"], rotations=exp["ssao_rotations"],
            taps=exp["ssao_filter_taps"], ssao_radius=ssao["radius"], ssao_bias=ssao["bias"],
            depth_tolerance=ssao["depth_tolerance"])


#: the window-space winding of a face turned towards the light in the shadow pass (SHADOW_VS),
#: for the seeded bug ``shadow_cull_back_faces``.  Measured: culling the other winding ("cw")
#: moves 34 % of courtyard-96x72's map texels (the lit faces go), culling this one 0.01 % (there
#: the nearest surface faces the light); on the default and fins scenes at 96 x 72 this one
#: moves 13.5 % and 14.6 % (nearest faces turned away from the light), the other 17.5 and 17.1 %
CULL_FRONT_FACE = "ccw"


def _f4(a):
    return np.ascontiguousarray(a, np.float32)


class Renderer:
    """One GL context and the compiled passes.  ``bugs``: names from :data:`BUGS` to seed."""

    def __init__(self, ctx=None, *, bugs=(), batch_size=32):
        unknown = set(bugs) - set(BUGS)
        if unknown:
            raise ValueError(f"unknown seeded bug(s) {sorted(unknown)}; known: {', '.join(BUGS)}")
        self.bugs = frozenset(bugs)
        self.batch_size = int(batch_size)
        self.ctx = ctx if ctx is not None else create_context()
        self.gl = glraw.GL()
        # NDC depth in [0, 1] as in the spec (Direct3D / Vulkan range), window origin at the
        # upper left.  The rasterization passes draw the image upside down (NDC y negated, so it
        # is bottom-up in memory, flipped on readback): measured with llvmpipe, that is what
        # makes the driver's fill rule the spec's top-left one.  Drawn the right way up it owns
        # the spec's bottom and left edges (60 of 150 pixels differ on the tests' "edges"
        # scene), and GL_LOWER_LEFT gives the same.  OpenGL leaves the rule to the driver:
        # check it on yours (tests/test_stages.py::test_coverage_on_pixel_centre_edges).
        self.gl.glClipControl(glraw.GL_UPPER_LEFT, glraw.GL_ZERO_TO_ONE)
        self.gl.check("glClipControl")
        header = "#version 430\n" + "".join(f"#define BUG_{b.upper()}\n" for b in sorted(self.bugs & GL_BUGS_IN_SHADERS))
        prog = lambda vs, fs: self.ctx.program(vertex_shader=header + vs, fragment_shader=header + fs)  # noqa: E731
        self.p_gbuffer = prog(shaders.GBUFFER_VS, shaders.GBUFFER_FS)
        self.p_shadow = prog(shaders.SHADOW_VS, shaders.SHADOW_FS)
        full = shaders.FULLSCREEN_VS
        self.p_global = prog(full, shaders.GLOBAL_FS)
        self.p_resolve = prog(full, shaders.RESOLVE_FS)
        self.p_ssao = prog(full, shaders.SSAO_FS)
        self.p_filter = prog(full, shaders.FILTER_FS)
        self.p_combine = prog(full, shaders.COMBINE_FS)
        self.mirror = -1.0 if "fill_bottom_right" in self.bugs else 1.0
        self.timings = {}
        self._scene = None  # (content digest, g-buffer VAO, shadow VAO, the buffers under them)

    def release(self):
        """Release every GL object this renderer holds: its programs and the scene's buffers."""
        self._drop_scene()
        for prog in (self.p_gbuffer, self.p_shadow, self.p_global, self.p_resolve, self.p_ssao, self.p_filter,
                     self.p_combine):
            prog.release()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.release()

    # ------------------------------------------------------------------ helpers
    @staticmethod
    @contextlib.contextmanager
    def _owned():
        """``with self._owned() as own: tex = own(self._texture(...))``: every object passed to
        ``own`` is released when the block ends, normally or by an exception."""
        with contextlib.ExitStack() as stack:
            def own(obj):
                stack.callback(obj.release)
                return obj
            yield own

    @staticmethod
    def _set(prog, name, value):
        if name not in prog:
            return  # optimised away (e.g. by a seeded bug)
        u = prog[name]
        if isinstance(value, np.ndarray):
            u.write(np.ascontiguousarray(value).tobytes())
        else:
            u.value = value

    def _texture(self, array, dtype="f4"):
        a = np.ascontiguousarray(array, np.int32 if dtype == "i4" else np.float32)
        comps = 1 if a.ndim == 2 else a.shape[2]
        tex = self.ctx.texture((a.shape[1], a.shape[0]), comps, a.tobytes(), dtype=dtype)
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        return tex

    def _target(self, width, height, comps, dtype="f4"):
        tex = self.ctx.texture((width, height), comps, dtype=dtype)
        tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
        return tex

    @staticmethod
    def _read(tex, comps=None, dtype=np.float32):
        w, h = tex.size
        c = tex.components
        a = np.frombuffer(tex.read(), dtype).reshape(h, w, c)
        a = a[..., :comps] if comps else a
        return np.ascontiguousarray(a[..., 0] if comps == 1 else a)

    def _fullscreen(self, prog, targets, textures, width, height, blend=False):
        """Draw one full-screen triangle of ``prog`` into the colour ``targets`` (moderngl textures)."""
        gl = self.gl
        fbo = gl.framebuffer([t.glo for t in targets])
        try:
            gl.glBindFramebuffer(glraw.GL_FRAMEBUFFER, fbo)
            self.ctx.viewport = (0, 0, width, height)
            for unit, (name, tex) in enumerate(textures.items()):
                if isinstance(tex, int):
                    gl.bind_texture_array(unit, tex)
                else:
                    tex.use(location=unit)
                self._set(prog, name, unit)
            self.ctx.disable(moderngl.DEPTH_TEST)
            if blend:
                self.ctx.enable(moderngl.BLEND)
                self.ctx.blend_func = moderngl.ONE, moderngl.ONE
            else:
                self.ctx.disable(moderngl.BLEND)
            vao = self.ctx.vertex_array(prog, [])
            try:
                vao.render(moderngl.TRIANGLES, vertices=3)
            finally:
                vao.release()
            self.ctx.disable(moderngl.BLEND)
        finally:
            gl.glBindFramebuffer(glraw.GL_FRAMEBUFFER, 0)
            gl.delete_framebuffer(fbo)

    def _scene_buffers(self, inp):
        """The scene's vertex arrays, uploaded once per scene.  Keyed by the arrays' contents (an
        ``id()`` is reused by the next array once the first is freed, and an array may be changed
        in place); the previous scene's buffers are released when another scene comes."""
        arrays = {"in_position": _f4(inp.vertices), "in_normal": _f4(inp.normals), "in_albedo": _f4(inp.albedo)}
        indices = np.ascontiguousarray(inp.indices, np.uint32)
        digest = hashlib.blake2b(digest_size=16)
        for a in (*arrays.values(), indices):
            digest.update(repr(a.shape).encode())
            digest.update(a.tobytes())
        key = digest.digest()
        if self._scene is None or self._scene[0] != key:
            self._drop_scene()
            vbo = {n: self.ctx.buffer(a.tobytes()) for n, a in arrays.items()}
            ibo = self.ctx.buffer(indices.tobytes())
            g = self.ctx.vertex_array(self.p_gbuffer, [(vbo[n], "3f", n) for n in vbo], index_buffer=ibo,
                                      index_element_size=4)
            s = self.ctx.vertex_array(self.p_shadow, [(vbo["in_position"], "3f", "in_position")], index_buffer=ibo,
                                      index_element_size=4)
            self._scene = (key, g, s, (*vbo.values(), ibo))
        return self._scene[1], self._scene[2]

    def _drop_scene(self):
        if self._scene is not None:
            _, g, s, buffers = self._scene
            self._scene = None
            for obj in (g, s, *buffers):
                obj.release()

    def _to_image(self, a):
        """Framebuffer memory (row 0 at the bottom) to the spec's [row, col] (row 0 at the top);
        the seeded fill-rule bug draws mirrored in x and y and so only needs the columns flipped."""
        return np.ascontiguousarray(a[:, ::-1] if self.mirror < 0 else a[::-1])

    def _camera_uniforms(self, prog, inp):
        for name, value in (("near", inp.near), ("far", inp.far), ("p00", inp.p00), ("p11", inp.p11),
                            ("size", (float(inp.width), float(inp.height)))):
            self._set(prog, name, value)

    # ------------------------------------------------------------------ stages
    def gbuffer(self, inp):
        """Rasterize the scene: depth (H, W) f4, normal, albedo (H, W, 3) f4, triangle_id (H, W) i4."""
        w, h = inp.width, inp.height
        vao, _ = self._scene_buffers(inp)
        with self._owned() as own:
            targets = [own(self._target(w, h, 1)), own(self._target(w, h, 4)), own(self._target(w, h, 4)),
                       own(self._target(w, h, 1, "i4"))]
            out = self._draw_gbuffer(inp, vao, targets)
        return {k: self._to_image(v) for k, v in out.items()}

    def _draw_gbuffer(self, inp, vao, targets):
        ctx, gl, w, h = self.ctx, self.gl, inp.width, inp.height
        depth = gl.depth_texture(w, h)
        fbo = gl.framebuffer([t.glo for t in targets], depth=depth)
        try:
            gl.glBindFramebuffer(glraw.GL_FRAMEBUFFER, fbo)
            ctx.viewport = (0, 0, w, h)
            gl.clear_color(0, (1.0, 1.0, 1.0, 1.0))
            gl.clear_color(1, (0.0, 0.0, 0.0, 0.0))
            gl.clear_color(2, (0.0, 0.0, 0.0, 0.0))
            gl.clear_color(3, (-1, -1, -1, -1))
            gl.clear_depth(1.0)
            ctx.disable(moderngl.BLEND)
            ctx.enable(moderngl.DEPTH_TEST)
            ctx.depth_func = "<"
            self._set(self.p_gbuffer, "view_projection", _f4(inp.view_projection.T))
            self._set(self.p_gbuffer, "mirror", self.mirror)
            vao.render(moderngl.TRIANGLES)
            ctx.disable(moderngl.DEPTH_TEST)
        finally:
            gl.glBindFramebuffer(glraw.GL_FRAMEBUFFER, 0)
            gl.delete_framebuffer(fbo)
            gl.delete_texture(depth)
        return {"depth": self._read(targets[0], 1), "normal": self._read(targets[1], 3),
                "albedo": self._read(targets[2], 3), "triangle_id": self._read(targets[3], 1, np.int32)}

    def _draw_maps(self, inp, tex, lights):
        """Rasterize the maps of ``lights`` into layers 0.. of the depth texture array ``tex``."""
        ctx, gl, r = self.ctx, self.gl, inp.resolution
        _, vao = self._scene_buffers(inp)
        ctx.disable(moderngl.BLEND)
        ctx.enable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"
        self._set(self.p_shadow, "resolution", float(r))
        self._set(self.p_shadow, "mirror", self.mirror)
        if "shadow_cull_back_faces" in self.bugs:
            ctx.enable(moderngl.CULL_FACE)
            ctx.front_face = CULL_FRONT_FACE
            ctx.cull_face = "back"
        for layer, light in enumerate(lights):
            fbo = gl.framebuffer([], depth=tex, depth_layer=layer)
            try:
                gl.glBindFramebuffer(glraw.GL_FRAMEBUFFER, fbo)
                ctx.viewport = (0, 0, r, r)
                gl.clear_depth(1.0)
                self._set(self.p_shadow, "rows", _f4(inp.shadow_matrices[light]))
                vao.render(moderngl.TRIANGLES)
            finally:
                gl.glBindFramebuffer(glraw.GL_FRAMEBUFFER, 0)
                gl.delete_framebuffer(fbo)
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.disable(moderngl.CULL_FACE)

    def _map_array(self, inp, layers):
        tex = self.gl.depth_texture_array(inp.resolution, layers)
        if "shadow_hardware_pcf" in self.bugs:
            self.gl.hardware_pcf(tex)
        return tex

    def shadow_maps(self, inp, lights):
        """(M, R, R) float32 maps of the given light indices, ``[row, col]`` = ``[y_texel, x_texel]``."""
        lights = [int(i) for i in lights]
        out = np.empty((len(lights), inp.resolution, inp.resolution), np.float32)
        for start in range(0, len(lights), self.batch_size):
            chunk = lights[start:start + self.batch_size]
            tex = self._map_array(inp, len(chunk))
            try:
                self._draw_maps(inp, tex, chunk)
                maps = self.gl.read_layers(tex, inp.resolution, len(chunk))
            finally:
                self.gl.delete_texture(tex)
            if "shadow_float16" in self.bugs:  # what the lookup reads (see GLOBAL_FS)
                maps = maps.astype(np.float16).astype(np.float32)
            out[start:start + len(chunk)] = [self._to_image(m) for m in maps]
        return out

    def global_pass(self, inp, gbuf, directions, irradiance, maps=None):
        """visibility (H, W), global and position (H, W, 3): the light loop over batches of maps.

        ``gbuf`` holds depth, normal, albedo, triangle_id; ``maps`` (N, R, R), if given, are
        uploaded instead of rasterized (to test the lookup alone)."""
        w, h, n = inp.width, inp.height, len(directions)
        weight = host.luminance(irradiance, bugs=self.bugs)
        lights = np.zeros((n, 6, 4), np.float32)
        lights[:, 0, :3] = directions
        lights[:, 1, :3] = irradiance
        lights[:, 1, 3] = weight
        lights[:, 2:5] = inp.shadow_matrices
        lights[:, 5, 0], lights[:, 5, 1] = inp.texel_size, inp.depth_range
        lights[:, 5, 2:] = inp.shifts
        with self._owned() as own:
            ssbo = own(self.ctx.buffer(lights.tobytes()))
            ssbo.bind_to_storage_buffer(0)
            tex = {"depth_tex": own(self._texture(gbuf["depth"])), "normal_tex": own(self._texture(gbuf["normal"])),
                   "id_tex": own(self._texture(gbuf["triangle_id"], "i4")), "noise_tex": own(self._texture(inp.noise))}
            albedo = own(self._texture(gbuf["albedo"]))
            acc = "f2" if "accumulate_float16" in self.bugs else "f4"
            rgbw, visible = own(self._target(w, h, 4, acc)), own(self._target(w, h, 4, acc))
            outputs = [own(self._target(w, h, 4)), own(self._target(w, h, 1)), own(self._target(w, h, 4))]
            return self._light_loop(inp, n, maps, tex, albedo, rgbw, visible, outputs)

    def _light_loop(self, inp, n, maps, tex, albedo, rgbw, visible, outputs):
        """The accumulation over batches of maps into ``rgbw``, ``visible``, then the resolve pass
        into ``outputs`` (global, visibility, position targets), read back."""
        w, h, r = inp.width, inp.height, inp.resolution
        fbo = self.gl.framebuffer([rgbw.glo, visible.glo])
        try:
            self.gl.glBindFramebuffer(glraw.GL_FRAMEBUFFER, fbo)
            self.gl.clear_color(0, (0.0, 0.0, 0.0, 0.0))
            self.gl.clear_color(1, (0.0, 0.0, 0.0, 0.0))
        finally:
            self.gl.glBindFramebuffer(glraw.GL_FRAMEBUFFER, 0)
            self.gl.delete_framebuffer(fbo)
        p = self.p_global
        self._camera_uniforms(p, inp)
        v2w = np.eye(4)
        v2w[:3] = inp.view_to_world
        self._set(p, "view_to_world", _f4(v2w.T))
        self._set(p, "world_to_view", _f4(inp.view[:3, :3].T))
        self._set(p, "eye", tuple(float(x) for x in inp.eye))
        self._set(p, "noise_radius", float(inp.noise_radius))
        self._set(p, "bias_texels", float(inp.bias_texels))
        self._set(p, "map_size", int(r))
        self._set(p, "noise_size", int(inp.noise.shape[0]))
        drawn = maps is None  # drawn maps are bottom-up in memory (and mirrored by the fill-rule bug)
        self._set(p, "flip_x", int(drawn and self.mirror < 0))
        self._set(p, "flip_y", int(drawn and self.mirror > 0))
        clock = time.perf_counter()
        for start in range(0, n, self.batch_size):
            chunk = list(range(start, min(n, start + self.batch_size)))
            array = self._map_array(inp, len(chunk))
            try:
                if maps is None:
                    self._draw_maps(inp, array, chunk)
                else:
                    self.gl.write_layers(array, maps[start:start + len(chunk)])
                self._set(p, "first", start)
                self._set(p, "count", len(chunk))
                # the maps on unit 0: with the seeded bug's sampler2DArrayShadow on unit 4 (or unit 1
                # in a two-sampler test) llvmpipe fails the draw with GL_INVALID_OPERATION
                self._fullscreen(p, [rgbw, visible], {"maps": array, **tex}, w, h, blend=True)
                self.ctx.finish()
            finally:
                self.gl.delete_texture(array)
        self.timings["lights"] = time.perf_counter() - clock
        out_g, out_v, out_p = outputs
        q = self.p_resolve
        self._camera_uniforms(q, inp)
        self._set(q, "view_to_world", _f4(v2w.T))
        self._fullscreen(q, [out_g, out_v, out_p],
                         {"rgbw_tex": rgbw, "visible_tex": visible, "albedo_tex": albedo,
                          "id_tex": tex["id_tex"], "depth_tex": tex["depth_tex"]}, w, h)
        return {"global": self._read(out_g, 3), "visibility": self._read(out_v, 1), "position": self._read(out_p, 3)}

    def ssao(self, inp, depth):
        """ao_raw (H, W) float32 from the depth buffer (docs/ssao.md, section 6)."""
        w, h = inp.width, inp.height
        k = np.zeros((len(inp.kernel), 4), np.float32)
        k[:, :3] = inp.kernel
        t = inp.rotations.shape[0]
        rot = np.zeros((t * t * 3, 4), np.float32)
        rot[:, :3] = inp.rotations.reshape(-1, 3)
        p = self.p_ssao
        self._camera_uniforms(p, inp)
        radius = inp.ssao_radius * (2.0 if "ssao_radius_doubled" in self.bugs else 1.0)
        self._set(p, "radius", float(radius))
        self._set(p, "bias", float(inp.ssao_bias))
        self._set(p, "samples", len(inp.kernel))
        self._set(p, "tile", int(t))
        with self._owned() as own:
            own(self.ctx.buffer(k.tobytes())).bind_to_storage_buffer(1)
            own(self.ctx.buffer(rot.tobytes())).bind_to_storage_buffer(2)
            out, dtex = own(self._target(w, h, 1)), own(self._texture(depth))
            self._fullscreen(p, [out], {"depth_tex": dtex}, w, h)
            return self._read(out, 1)

    def filter(self, inp, ao_raw, depth):
        """ao (H, W) float32: the edge-aware tent filter (docs/ssao.md, section 7)."""
        w, h = inp.width, inp.height
        taps = np.asarray(inp.taps, np.float64)
        if "dither_filter_off" in self.bugs:
            taps = taps[len(taps) // 2:len(taps) // 2 + 1]
        padded = np.zeros(17, np.float32)
        padded[:len(taps)] = taps
        p = self.p_filter
        self._camera_uniforms(p, inp)
        self._set(p, "taps", padded)
        self._set(p, "half_width", len(taps) // 2)
        self._set(p, "tolerance", float(inp.depth_tolerance))
        with self._owned() as own:
            out, dtex, atex = own(self._target(w, h, 1)), own(self._texture(depth)), own(self._texture(ao_raw))
            self._fullscreen(p, [out], {"depth_tex": dtex, "ao_tex": atex}, w, h)
            return self._read(out, 1)

    def combine(self, inp, global_image, ao):
        """final (H, W, 3) float32 = global x ao."""
        with self._owned() as own:
            out = own(self._target(inp.width, inp.height, 4))
            g, a = own(self._texture(global_image)), own(self._texture(ao))
            self._fullscreen(self.p_combine, [out], {"global_tex": g, "ao_tex": a}, inp.width, inp.height)
            return self._read(out, 3)

    def lights(self, inp):
        """(directions, irradiance) sampled from the probe on the host (the built-in default probe);
        the exported tables for any other probe."""
        if inp.probe_is_default:
            return host.sample_probe(len(inp.light_directions), bugs=self.bugs)
        return inp.light_directions, inp.light_irradiance

    def render(self, inp):
        """The whole frame from the scene, camera and tables: every layer the oracle writes."""
        t = {}
        clock = time.perf_counter()

        def lap(name):
            nonlocal clock
            self.ctx.finish()
            now = time.perf_counter()
            t[name] = now - clock
            clock = now

        directions, irradiance = self.lights(inp)
        lap("lights_setup")
        out = self.gbuffer(inp)
        lap("gbuffer")
        out.update(self.global_pass(inp, out, directions, irradiance))
        lap("global")
        out["ao_raw"] = self.ssao(inp, out["depth"])
        lap("ssao")
        out["ao"] = self.filter(inp, out["ao_raw"], out["depth"])
        lap("filter")
        out["final"] = self.combine(inp, out["global"], out["ao"])
        lap("combine")
        out["light_directions"], out["light_irradiance"] = directions, irradiance
        self.timings = t
        return out
