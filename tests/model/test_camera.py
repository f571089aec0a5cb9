"""Camera, projection and automatic framing against expectations derived by hand (docs/spec.md,
"Coordinate systems"), not against the code's own formulas."""
import itertools
import math

import numpy as np
import pytest

import hybridocc as ho
from hybridocc.model.camera import look_at, view_depth_from_ndc


def _ndc(camera, world):
    clip = camera.view_projection @ np.append(np.asarray(world, np.float64), 1.0)
    return clip[:3] / clip[3]


def test_look_at_down_minus_z_is_a_translation():
    np.testing.assert_array_equal(look_at((0.0, 0.0, 5.0), (0.0, 0.0, 0.0)),
                                  [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -5], [0, 0, 0, 1]])


def test_look_at_from_plus_x():
    # forward (-1, 0, 0); right = forward x up = (0, 0, -1); true up = right x forward = (0, 1, 0)
    v = look_at((3.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    np.testing.assert_allclose(v, [[0, 0, -1, 0], [0, 1, 0, 0], [1, 0, 0, -3], [0, 0, 0, 1]], atol=1e-15)
    # world +Z is on the camera's left, 3 units in front
    np.testing.assert_allclose(v @ [0.0, 0.0, 1.0, 1.0], [-1.0, 0.0, -3.0, 1.0], atol=1e-15)


@pytest.mark.parametrize("width, height, fov, p00, p11", [
    (100, 100, 90.0, 1.0, 1.0),                              # t = tan 45 = 1, a = 1
    (200, 100, 60.0, math.sqrt(3) / 2, math.sqrt(3)),        # t = 1/sqrt 3, a = 2
])
def test_projection_matrix(width, height, fov, p00, p11):
    cam = ho.Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), fov_y=fov, near=1.0, far=10.0, width=width, height=height)
    p = cam.projection_matrix
    np.testing.assert_allclose(p, [[p00, 0, 0, 0], [0, p11, 0, 0], [0, 0, 10 / (1 - 10), 10 / (1 - 10)],
                                   [0, 0, -1, 0]], rtol=1e-15, atol=1e-15)


def test_a_point_projects_where_the_window_convention_says():
    cam = ho.Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), fov_y=90.0, near=1.0, far=10.0, width=100, height=100)
    # world (1, 1, 0): view (1, 1, -5), d = 5: NDC (0.2, 0.2), z = f (d - n) / (d (f - n)) = 40 / 45
    np.testing.assert_allclose(_ndc(cam, (1.0, 1.0, 0.0)), [0.2, 0.2, 40 / 45], rtol=1e-14)
    # near and far planes at NDC depth 0 and 1; the view-space corner (d, d, -d) at NDC (1, 1)
    np.testing.assert_allclose(_ndc(cam, (0.0, 0.0, 4.0))[2], 0.0, atol=1e-15)
    np.testing.assert_allclose(_ndc(cam, (0.0, 0.0, -5.0))[2], 1.0, rtol=1e-15)
    np.testing.assert_allclose(_ndc(cam, (3.0, 3.0, 2.0))[:2], [1.0, 1.0], rtol=1e-15)
    np.testing.assert_allclose(view_depth_from_ndc(40 / 45, 1.0, 10.0), 5.0, rtol=1e-14)


def test_view_to_world_inverts_the_view():
    cam = ho.Camera((2.0, 3.0, -4.0), (0.5, 0.0, 1.0))
    p = np.array([0.3, -1.2, 2.5, 1.0])
    np.testing.assert_allclose(cam.view_to_world @ (cam.view_matrix @ p), p[:3], atol=1e-14)


@pytest.mark.parametrize("bounds", [((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0)), ((1.0, 2.0, 3.0), (3.0, 3.0, 7.0))])
def test_frame_bounds_sees_the_box_at_the_smallest_distance(bounds):
    width, height = 160, 90
    cam = ho.frame_bounds(bounds, width, height)
    b = np.asarray(bounds)
    centre = b.mean(axis=0)
    np.testing.assert_allclose(cam.target, centre)
    az, el = math.radians(30), math.radians(32)
    back = np.asarray(cam.eye) - centre
    np.testing.assert_allclose(back / np.linalg.norm(back), [math.sin(az) * math.cos(el), math.sin(el),
                                                             math.cos(az) * math.cos(el)], atol=1e-12)
    assert cam.fov_y == 40.0 and cam.up == (0.0, 1.0, 0.0)
    corners = [b[[i, j, k], [0, 1, 2]] for i, j, k in itertools.product((0, 1), repeat=3)]
    ndc = np.array([_ndc(cam, c) for c in corners])
    # inside the field of view shrunk by 4 %, and touching it: no nearer camera would fit
    assert np.abs(ndc[:, :2]).max() <= 1 / 1.04 + 1e-12
    np.testing.assert_allclose(np.abs(ndc[:, :2]).max(), 1 / 1.04, rtol=1e-9)
    depths = np.array([-(cam.view_matrix @ np.append(c, 1.0))[2] for c in corners])
    np.testing.assert_allclose(cam.near, 0.98 * depths.min(), rtol=1e-12)
    np.testing.assert_allclose(cam.far, 1.02 * depths.max(), rtol=1e-12)
    assert (0 < ndc[:, 2]).all() and (ndc[:, 2] < 1).all()


def test_window_convention_puts_a_point_in_the_pixel_the_spec_names():
    """Pixel (row 40, col 60) of a 100 x 100 image has its centre at window (60.5, 40.5): NDC
    (0.21, 0.19) (y up, rows down), i.e. world (1.05, 0.95, 0) for this camera at d = 5.  A
    triangle of +-0.02 around it (+-0.2 pixel) covers that pixel and no other."""
    cam = ho.Camera((0.0, 0.0, 5.0), (0.0, 0.0, 0.0), fov_y=90.0, near=1.0, far=10.0, width=100, height=100)
    c = np.array([1.05, 0.95, 0.0])
    v = np.array([c + (-0.02, -0.02, 0), c + (0.02, -0.02, 0), c + (0.0, 0.02, 0)], np.float32)
    scene = ho.Scene(v, np.array([[0, 1, 2]], np.int32), np.tile(np.float32([0, 0, 1]), (3, 1)),
                     np.full((3, 3), 0.5, np.float32), "dot")
    covered = np.argwhere(ho.rasterize(scene, cam).triangle_id >= 0)
    assert covered.tolist() == [[40, 60]]
