"""Base-colour textures (docs/spec.md "Textures"): the sampling rule and texel placement."""
import numpy as np
import pytest

import hybridocc as ho
from hybridocc.errors import ParameterError, SceneError
from hybridocc.model.texture import Texture, texture_from_srgb8
from hybridocc.stages.raster import rasterize
from hybridocc.stages.texture import apply_textures, sample_texture

N = 8  # checkerboard texels per side


def checker_texture(wrap="clamp"):
    cells = (np.add.outer(np.arange(N), np.arange(N)) % 2).astype(np.uint8) * 255  # row j, column i
    return texture_from_srgb8(np.stack([cells, 255 - cells, np.full_like(cells, 255)], axis=-1), wrap, wrap)


def test_texel_centres_return_texels_exactly():
    rng = np.random.default_rng(3)
    image = rng.random((5, 7, 3)).astype(np.float32)
    tex = Texture(image, "repeat", "repeat")
    j, i = np.meshgrid(np.arange(5), np.arange(7), indexing="ij")
    uv = np.stack([(i + 0.5) / 7, 1.0 - (j + 0.5) / 5], axis=-1).reshape(-1, 2)  # v = 0 is the bottom row
    got = sample_texture(tex, uv).reshape(5, 7, 3)
    assert np.abs(got - image).max() < 1e-6  # float32 uv rounding only


def test_midpoint_between_texels_is_their_mean_and_wraps():
    image = np.zeros((1, 4, 3), np.float32)
    image[0, :, 0] = [0.0, 0.25, 0.5, 1.0]
    for wrap, left_edge in (("repeat", 0.5 * (1.0 + 0.0)), ("clamp", 0.0), ("mirror", 0.0)):
        tex = Texture(image, wrap, wrap)
        assert sample_texture(tex, [[0.25, 0.5]])[0, 0] == pytest.approx(0.125)  # between texels 0 and 1
        assert sample_texture(tex, [[0.0, 0.5]])[0, 0] == pytest.approx(left_edge)  # between texels -1 and 0
    rep = Texture(image, "repeat", "repeat")
    assert np.array_equal(sample_texture(rep, [[0.3125, 0.5]]), sample_texture(rep, [[-1.6875, 0.5]]))
    mir = Texture(image, "mirror", "mirror")
    assert sample_texture(mir, [[1.0 + 0.375, 0.5]])[0, 0] == pytest.approx(0.5)  # texel 5 mirrors onto texel 2
    clamp = Texture(image, "clamp", "clamp")
    assert sample_texture(clamp, [[7.0, -3.0]])[0, 0] == 1.0


def test_nan_uv_refused():
    with pytest.raises(ParameterError):
        sample_texture(checker_texture(), [[np.nan, 0.0]])


def quad_scene(uv_scale=1.0, nan=False):
    v = np.array([[-1, 0, 1], [1, 0, 1], [1, 0, -1], [-1, 0, -1]], np.float32)  # ground, x and z in [-1, 1]
    uv = np.stack([(v[:, 0] + 1) / 2, (1 - v[:, 2]) / 2], axis=1) * uv_scale  # u along +x, v along -z
    if nan:
        uv[2, 0] = np.nan
    n = np.tile([0.0, 1.0, 0.0], (4, 1))
    return ho.Scene(v, [[0, 1, 2], [0, 2, 3]], n, np.ones((4, 3)), "quad", uv, [0, 0], (checker_texture(),))


def test_scene_refuses_nan_uv():
    with pytest.raises(SceneError, match="NaN"):
        quad_scene(nan=True)


def independent_uv(cam, scene_uv_scale=1.0):
    """Ray-plane intersection with y = 0 of every pixel centre, in float64, -> (u, v)."""
    eye, target = np.array(cam.eye, float), np.array(cam.target, float)
    f = (target - eye) / np.linalg.norm(target - eye)
    r = np.cross(f, cam.up); r /= np.linalg.norm(r)
    u_ = np.cross(r, f)
    t = np.tan(np.radians(cam.fov_y) / 2)
    ys, xs = np.mgrid[0:cam.height, 0:cam.width] + 0.5
    d = (f + ((2 * xs / cam.width - 1) * t * cam.width / cam.height)[..., None] * r
         + ((1 - 2 * ys / cam.height) * t)[..., None] * u_)
    s = -eye[1] / d[..., 1]
    p = eye + s[..., None] * d
    return np.stack([(p[..., 0] + 1) / 2, (1 - p[..., 2]) / 2], axis=-1) * scene_uv_scale


def test_checkerboard_quad_places_texels_exactly():
    """An oblique camera (strong perspective): every covered pixel's albedo is the bilinear sample
    at the UV of an independent ray-plane intersection; near texel centres, it is that texel."""
    scene = quad_scene()
    cam = ho.Camera((0.3, 1.2, 2.2), (0.0, 0.0, -0.2), fov_y=50.0, width=96, height=72)
    g = rasterize(scene, cam)
    uv_layer, albedo = apply_textures(scene, g.triangle_id, g.barycentrics, g.albedo)
    covered = g.triangle_id >= 0
    assert covered.mean() > 0.3
    exact = independent_uv(cam)
    inside = covered & (exact > 0.01).all(-1) & (exact < 0.99).all(-1)
    # perspective-correct UVs; corners snap to 1/256 pixel, which moves a UV by up to ~1/512 of the
    # quad's ~60-pixel width, i.e. ~3e-5
    assert np.abs(uv_layer[inside] - exact[inside]).max() < 1e-4
    x, y = exact[..., 0] * N, (1 - exact[..., 1]) * N  # texel space, texel centres at +0.5
    col, row = np.floor(x).astype(int), np.floor(y).astype(int)
    near_centre = inside & (np.abs(x - col - 0.5) < 0.08) & (np.abs(y - row - 0.5) < 0.08)
    assert near_centre.sum() > 20
    white = ((row + col) % 2 == 1)  # the texture's red channel: 1 where (j + i) is odd
    red = albedo[..., 0]
    assert np.all(np.abs(red[near_centre] - white[near_centre]) < 0.2)
    # everywhere inside: the bilinear rule written independently (clamp: no wrap inside the quad)
    xs, ys = x - 0.5, y - 0.5
    x0, y0 = np.floor(xs), np.floor(ys)
    fx, fy = xs - x0, ys - y0
    cell = lambda jj, ii: ((np.clip(jj, 0, N - 1) + np.clip(ii, 0, N - 1)) % 2).astype(float)
    expect = ((1 - fx) * (1 - fy) * cell(y0, x0) + fx * (1 - fy) * cell(y0, x0 + 1)
              + (1 - fx) * fy * cell(y0 + 1, x0) + fx * fy * cell(y0 + 1, x0 + 1))
    assert np.abs(red[inside] - expect[inside]).max() < 1e-3
    assert np.all(albedo[..., 2][covered] == 1.0) and np.all(albedo[~covered] == 0)
    assert np.all(uv_layer[~covered] == 0)


def test_untextured_scene_is_untouched():
    scene = ho.Scene(quad_scene().vertices, quad_scene().faces, quad_scene().normals, np.full((4, 3), 0.5), "q")
    cam = ho.Camera((0.3, 1.2, 2.2), (0.0, 0.0, -0.2), width=16, height=12)
    g = rasterize(scene, cam)
    uv, albedo = apply_textures(scene, g.triangle_id, g.barycentrics, g.albedo)
    assert uv is None and albedo is g.albedo
