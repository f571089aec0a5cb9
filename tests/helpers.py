"""Plain helpers shared by test modules (imported as ``helpers``; see conftest.py)."""
import numpy as np

import hybridocc as ho

#: the small configuration most tests render: fast, still covers every stage
SMALL = dict(width=64, height=48, lights=8, shadow_resolution=64, ssao_samples=8)
#: the same as command-line options
SMALL_ARGS = ["--width", "64", "--height", "48", "--lights", "8", "--shadow-res", "64", "--ssao-samples", "8"]


def small_settings(**overrides):
    return ho.RenderSettings(**{**SMALL, **overrides})


def top_camera(height=10.0, fov=40.0, size=256):
    """Straight down: the ground plane maps uniformly onto the image (constant pixel area)."""
    return ho.Camera((0.0, height, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), fov, height - 3.0, height + 1.0, size,
                     size)


def pixel_area_on_ground(cam):
    """World area of one pixel of :func:`top_camera` on the plane y = 0."""
    side = 2.0 * cam.eye[1] * np.tan(np.radians(cam.fov_y) / 2.0)
    return (side / cam.height) ** 2


def window_matrix(width, height):
    """(x_win, y_win, z) -> clip with w = 1: window coordinates exact for power-of-two sizes."""
    return np.array([[2.0 / width, 0, 0, -1], [0, -2.0 / height, 0, 1], [0, 0, 1, 0], [0, 0, 0, 1]])


def same_array_bits(a, b):
    """Same dtype, shape and bytes."""
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()
