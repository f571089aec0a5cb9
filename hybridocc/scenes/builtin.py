"""The built-in scenes: ``default`` (both effects of the paper), ``sphere`` (analytic shadow) and
``plane`` (no occlusion at all)."""
import math

import numpy as np

from ..model.scene import concatenate_parts, mesh_part
from .build import grid
from .primitives import (box, compose, cylinder, icosphere, rotation_matrix, torus, transformed, translated,
                         translation_matrix)

__all__ = ["default_scene", "sphere_scene", "plane_scene"]


def _relief_height(x, z):
    """A panel of V-shaped creases and square pits, 0.18 high, for the local part to find."""
    u = (x * 6.0) % 1.0
    crease = 0.12 * np.abs(2.0 * u - 1.0)
    pits = ((np.abs((z * 4.0) % 1.0 - 0.5) < 0.2) & (np.abs(u - 0.5) < 0.2)) * -0.06
    return crease + pits + 0.08


def default_scene():
    """The built-in default scene: about 100k triangles showing both effects of the paper.

    Large occluders (a sphere floating above the ground, an upright torus, a box arch) cast
    wide soft shadows on a finely tessellated ground plane -- the global part's job.  A grid of
    thin pillars and a relief panel of creases and pits hold small concave detail that only the
    local part resolves.  Every part comes from :mod:`~hybridocc.scenes.primitives` (no trimesh).
    """
    parts = [
        mesh_part(grid(128, 128, 6.5, 6.5), (0.72, 0.72, 0.70)),
        mesh_part(translated(icosphere(subdivisions=5, radius=0.9), (-1.35, 1.2, -1.0)), (0.80, 0.30, 0.25)),
        mesh_part(transformed(torus(0.75, 0.22, major_sections=128, minor_sections=48),  # upright, turned
                              compose(translation_matrix((1.45, 0.97, -1.2)), rotation_matrix((0.0, 1.0, 0.0), -0.6))),
                  (0.25, 0.45, 0.80)),
        mesh_part(translated(grid(144, 96, 1.8, 1.2, _relief_height), (-1.45, 0.0, 1.45)), (0.85, 0.65, 0.35)),
    ]
    for bx in (-0.55, 0.55):  # arch legs and lintel
        parts.append(mesh_part(translated(box((0.25, 1.1, 0.5)), (bx, 0.55, -0.1)),
                               (0.75, 0.75, 0.72), crease_degrees=30))
    parts.append(mesh_part(translated(box((1.35, 0.25, 0.5)), (0.0, 1.225, -0.1)),
                           (0.75, 0.75, 0.72), crease_degrees=30))
    upright = transformed(cylinder(radius=0.055, height=0.6, sections=40),
                          rotation_matrix((1.0, 0.0, 0.0), -0.5 * math.pi))  # Z -> Y
    for ix in range(8):  # a grid of thin pillars: narrow gaps between them darken locally
        for iz in range(8):
            pillar = translated(upright, (0.75 + 0.2 * ix, 0.3, 0.65 + 0.2 * iz))
            parts.append(mesh_part(pillar, (0.92, 0.90, 0.85), crease_degrees=30))
    return concatenate_parts(parts, "default")


def sphere_scene(*, radius=0.5, height=1.0, ground=6.0, ground_cells=64, subdivisions=4):
    """A sphere of ``radius`` centred ``height`` above a square ground of side ``ground``.

    Used for the analytic shadow test: under a directional light at angle theta from the
    vertical, the sphere's shadow on the ground is an ellipse of area pi r^2 / cos(theta).
    """
    return concatenate_parts([
        mesh_part(grid(ground_cells, ground_cells, ground, ground), (0.8, 0.8, 0.8)),
        mesh_part(translated(icosphere(subdivisions=subdivisions, radius=radius), (0.0, height, 0.0)),
                  (0.8, 0.8, 0.8)),
    ], "sphere")


def plane_scene(*, size=4.0, cells=8):
    """An unoccluded flat square of side ``size`` at y = 0 facing +Y (albedo 0.8)."""
    return concatenate_parts([mesh_part(grid(cells, cells, size, size), (0.8, 0.8, 0.8))], "plane")
