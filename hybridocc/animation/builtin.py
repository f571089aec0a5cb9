"""The built-in animated scenes: deforming non-manifold objects and rigid objects in motion.

Each is an :class:`~hybridocc.animation.ObjectAnimation` (docs/animation.md) under the
default probe, looping with period :data:`PERIOD_S` = 2 s (frame ``k`` at ``t = k / fps``;
``default_frames`` = one loop, 48 frames at 24 fps):

* ``flag`` (about 38k triangles): a three-pane banner on a pole -- the panes share the hoist
  column of vertices, so every hoist edge has three triangles (non-manifold) and every other
  border is open -- waving with a travelling wave; a ball bouncing with squash and stretch
  (deformed and moved); a torus tumbling about a tilted axis; a box sliding and turning; all
  over a ground plane.
* ``tube`` (about 24k triangles): an open tube (no caps: you see into it) of elliptical
  section that bends back and forth, twists and pulses along its length; a ring orbiting it;
  a static box.

Geometry comes from numpy and hybridocc's own primitives (:mod:`hybridocc.scenes.primitives`,
no trimesh); every pose is computed in
float64 and rounded to float32 once, in the Scene.  Trigonometry goes through Python's
``math`` (libm, :mod:`hybridocc._setup_math`), never NumPy's SIMD kernels, like every other
set-up value (docs/reproducibility.md): per-vertex ``sin``/``cos`` tables are built once
when the animation is made, and each frame combines them with a few ``math.sin`` /
``math.cos`` of the time (and per-ring values of the tube) by angle addition, using only
``+ - * /`` and ``sqrt`` per vertex.  So a pose depends on libm only, and so does the rest
geometry of the primitives (ball, torus, box, pole, ring), like that of the static built-in
scenes.
"""
import math
import os

import numpy as np

from .. import _setup_math as smath
from ..errors import InputFileError, ParameterError
from ..model.scene import Scene
from ..scenes.build import grid
from ..scenes.primitives import box, cylinder, icosphere, torus, transformed, translated
from .model import DEFAULT_FPS, AnimatedObject, Animation, ObjectAnimation, compose, rotation_matrix, translation_matrix
from .sequences import GLOB_MAGIC, load_mesh_sequence

#: every built-in animation loops with this period, in seconds
PERIOD_S = 2.0
OMEGA = 2.0 * np.pi / PERIOD_S

GROUND_ALBEDO = (0.72, 0.72, 0.70)


def _static(mesh, albedo, name, *, crease_degrees=None):
    return AnimatedObject.from_trimesh(mesh, albedo, crease_degrees=crease_degrees, name=name)


def _upright_cylinder(radius, height, sections, centre):
    mesh = transformed(cylinder(radius=radius, height=height, sections=sections),
                       rotation_matrix((1.0, 0.0, 0.0), -0.5 * math.pi))  # Z -> Y
    return translated(mesh, centre)


# --------------------------------------------------------------------------- flag


def banner_mesh(cells_fly=48, cells_height=28, panes=3):
    """Topology and surface parameters of the banner: ``panes`` sheets on one hoist column.

    Returns
    -------
    faces : (F, 3) int64
        Every pane's triangles; panes 1.. reuse pane 0's hoist column (u = 0), so each hoist
        edge has ``panes`` triangles (non-manifold for 3 or more) and the other borders are open.
    u, w : (V,) float64
        Position along the fly (0 at the hoist, 1 at the free end) and up the banner (0 .. 1).
    pane : (V,) int64
        The pane of each vertex (0 for the shared hoist column).
    """
    nu, nw = cells_fly, cells_height
    us = np.linspace(0.0, 1.0, nu + 1)
    ws = np.linspace(0.0, 1.0, nw + 1)
    # pane 0: (nw + 1) rows of (nu + 1) vertices; the others: the same rows without the hoist column
    first = np.arange((nw + 1) * (nu + 1)).reshape(nw + 1, nu + 1)
    indices, u, w, pane = [first], [np.tile(us, nw + 1)], [np.repeat(ws, nu + 1)], [np.zeros(first.size, np.int64)]
    count = first.size
    for p in range(1, panes):
        idx = np.empty_like(first)
        idx[:, 0] = first[:, 0]
        idx[:, 1:] = count + np.arange((nw + 1) * nu).reshape(nw + 1, nu)
        count += (nw + 1) * nu
        indices.append(idx)
        u.append(np.tile(us[1:], nw + 1))
        w.append(np.repeat(ws, nu))
        pane.append(np.full((nw + 1) * nu, p, np.int64))
    faces = []
    for idx in indices:
        a, b, c, d = idx[:-1, :-1], idx[:-1, 1:], idx[1:, :-1], idx[1:, 1:]
        faces += [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([b, d, c], -1).reshape(-1, 3)]
    return np.concatenate(faces).astype(np.int64), np.concatenate(u), np.concatenate(w), np.concatenate(pane)


def flag_animation(*, fps=DEFAULT_FPS, pole=(-0.9, -1.2), fly_length=1.9, height=1.1, hoist_bottom=1.55):
    """The built-in ``flag`` animation (see the module docstring).

    Parameters
    ----------
    fps : float, keyword-only
    pole : (x, z) of the flagpole's axis
    fly_length, height : the banner's size; hoist_bottom : height of its lower edge

    Returns
    -------
    ObjectAnimation
        Unbounded, ``period_s`` = 2.
    """
    px, pz = pole
    pole_radius = 0.045
    faces, u, w, pane = banner_mesh()
    angle = np.array([0.0, 0.42, -0.42])[pane]  # the panes fan out from the hoist, radians
    fly_dir = np.stack([smath.cos(angle), np.zeros_like(angle), smath.sin(angle)], axis=1)
    side_dir = np.stack([-smath.sin(angle), np.zeros_like(angle), smath.cos(angle)], axis=1)
    hoist = np.array([px + pole_radius, hoist_bottom, pz])
    # the wave sin(2 pi 1.1 u + phase + 0.6 w - omega t), by angle addition from set-up tables
    space_phase = 2.0 * math.pi * 1.1 * u + np.array([0.0, 0.5 * math.pi, math.pi])[pane] + 0.6 * w
    sin_space, cos_space = smath.sin(space_phase), smath.cos(space_phase)
    gain = np.array([1.0, 0.8, 0.8])[pane] * u * np.sqrt(u)  # grows as u^1.5 from the hoist

    def banner(t, rest):
        sin_t, cos_t = math.sin(OMEGA * t), math.cos(OMEGA * t)
        wave = sin_space * cos_t - cos_space * sin_t
        amplitude = 0.17 * gain * (1.0 + 0.25 * sin_t)
        droop = 0.10 * u * u * (0.8 + 0.2 * math.cos(OMEGA * t + 1.0))
        s = fly_length * u * (1.0 - 0.03 * u * (1.0 + sin_t))  # the fly end pulls in as it waves
        offset = (s[:, None] * fly_dir + (amplitude * wave)[:, None] * side_dir)
        offset[:, 1] += height * w - droop
        return hoist + offset

    rest = hoist + (fly_length * u)[:, None] * fly_dir + np.stack([0 * u, height * w, 0 * u], axis=1)

    ball_radius, ball_x, ball_z, rise = 0.42, 0.75, -0.35, 1.1

    def squash(t):
        contact = 1.0 - abs(math.sin(math.pi * t / PERIOD_S))  # 1 when the ball touches the ground
        sy = 1.0 - 0.22 * (contact * contact) * (contact * contact)
        return sy, 1.0 / math.sqrt(sy)

    def ball_deform(t, v):
        sy, sxz = squash(t)
        return v * np.array([sxz, sy, sxz])  # volume-preserving squash

    def ball_motion(t):
        sy, _ = squash(t)
        height = ball_radius * sy + rise * abs(math.sin(math.pi * t / PERIOD_S))
        return translation_matrix((ball_x, height, ball_z))

    def torus_motion(t):
        return compose(translation_matrix((1.45, 1.3 + 0.15 * math.sin(OMEGA * t), -1.35)),
                       rotation_matrix((0.3, 0.2, 1.0), OMEGA * t),
                       rotation_matrix((1.0, 0.0, 0.0), 0.5 * math.pi))

    def box_motion(t):
        return compose(translation_matrix((-0.3 + 0.9 * math.sin(OMEGA * t), 0.275, 1.35)),
                       rotation_matrix((0.0, 1.0, 0.0), 0.25 * OMEGA * t))  # a quarter turn per loop

    objects = [
        _static(grid(96, 96, 4.8, 4.8), GROUND_ALBEDO, "ground"),
        _static(_upright_cylinder(pole_radius, 2.8, 32, (px, 1.4, pz)), (0.55, 0.50, 0.45), "pole",
                crease_degrees=30),
        AnimatedObject(rest, faces, (0.85, 0.18, 0.15), deform=banner, name="banner"),
        AnimatedObject.from_trimesh(icosphere(subdivisions=4, radius=ball_radius),
                                    (0.95, 0.75, 0.20), deform=ball_deform, motion=ball_motion, name="ball"),
        AnimatedObject.from_trimesh(torus(0.5, 0.14, major_sections=96, minor_sections=32),
                                    (0.25, 0.45, 0.80), motion=torus_motion, name="torus"),
        AnimatedObject.from_trimesh(box((0.55, 0.55, 0.55)), (0.75, 0.75, 0.72),
                                    crease_degrees=30, motion=box_motion, name="box"),
    ]
    return ObjectAnimation(objects, name="flag", fps=fps, period_s=PERIOD_S)


# --------------------------------------------------------------------------- tube


def tube_mesh(rings=96, sections=48):
    """Topology and parameters of an open tube: ``rings + 1`` rings of ``sections`` vertices.

    Returns faces (F, 3) int64 (no caps; the seam wraps), s (V,) float64 in [0, 1] along the
    tube and phi (V,) float64 in [0, 2 pi) around it.
    """
    s = np.repeat(np.linspace(0.0, 1.0, rings + 1), sections)
    phi = np.tile(np.arange(sections) * (2.0 * math.pi / sections), rings + 1)
    ring = np.arange(rings)[:, None] * sections
    j = np.arange(sections)[None, :]
    a, b = ring + j, ring + (j + 1) % sections
    c, d = a + sections, b + sections
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([b, d, c], -1).reshape(-1, 3)])
    return faces.astype(np.int64), s, phi


def tube_animation(*, fps=DEFAULT_FPS, length=2.4, semi_axes=(0.30, 0.16)):
    """The built-in ``tube`` animation (see the module docstring).

    The centre line is a circular arc of curvature ``kappa(t) = 0.85 sin(omega t)`` rising
    from the ground in a fixed vertical plane (kappa = 0, a straight tube, is exact); the
    elliptical section twists by up to 3.5 rad at the top and pulses along the tube.

    Returns
    -------
    ObjectAnimation
        Unbounded, ``period_s`` = 2.
    """
    faces, s, phi = tube_mesh()
    sa, sb = semi_axes
    psi = 0.6
    e_b = np.array([math.cos(psi), 0.0, math.sin(psi)])  # bending direction (horizontal)
    e_p = np.array([-math.sin(psi), 0.0, math.cos(psi)])  # perpendicular to the bending plane
    up = np.array([0.0, 1.0, 0.0])
    base = np.array([-0.2, 0.01, -0.2])
    rings = np.unique(s)  # the ring parameters, in order; s == rings[ring]
    ring = np.searchsorted(rings, s)
    sin_phi, cos_phi = smath.sin(phi), smath.cos(phi)
    pulse_space = 2.0 * math.pi * 1.5 * rings
    sin_pulse, cos_pulse = smath.sin(pulse_space), smath.cos(pulse_space)

    def pose(t):
        arc = length * rings
        kappa = 0.85 * math.sin(OMEGA * t)
        x = kappa * arc  # bend angle at each ring
        sin_x, cos_x = smath.sin(x), smath.cos(x)
        if kappa == 0.0:
            along_b, along_up = np.zeros_like(arc), arc
        else:
            along_b, along_up = (1.0 - cos_x) / kappa, sin_x / kappa
        centre = base + along_b[:, None] * e_b + along_up[:, None] * up
        normal = cos_x[:, None] * e_b - sin_x[:, None] * up
        twist = rings * (1.5 + 2.0 * math.sin(OMEGA * t + 0.7))
        sin_tw, cos_tw = smath.sin(twist), smath.cos(twist)
        sin_t, cos_t = math.sin(OMEGA * t), math.cos(OMEGA * t)
        pulse = 1.0 + 0.12 * (sin_pulse * cos_t - cos_pulse * sin_t)  # sin(2 pi 1.5 s - omega t)
        # cos / sin of phi + twist by angle addition: per-vertex tables x per-ring values
        cos_a = cos_phi * cos_tw[ring] - sin_phi * sin_tw[ring]
        sin_a = sin_phi * cos_tw[ring] + cos_phi * sin_tw[ring]
        radial = (sa * pulse[ring] * cos_a)[:, None] * normal[ring] + (sb * pulse[ring] * sin_a)[:, None] * e_p
        return centre[ring] + radial

    def ring_motion(t):
        a = OMEGA * t
        return compose(translation_matrix((1.25 * math.cos(a) - 0.2, 0.9 + 0.25 * math.sin(2.0 * a),
                                           1.25 * math.sin(a) - 0.2)),
                       rotation_matrix((0.0, 1.0, 0.0), -a),
                       rotation_matrix((1.0, 0.0, 0.0), 0.5))

    rest = base + np.stack([sa * cos_phi, length * s, sb * sin_phi], axis=1)
    objects = [
        _static(grid(80, 80, 4.4, 4.4), GROUND_ALBEDO, "ground"),
        AnimatedObject(rest, faces, (0.30, 0.70, 0.45), deform=lambda t, v: pose(t), name="tube"),
        AnimatedObject.from_trimesh(torus(0.32, 0.07, major_sections=64, minor_sections=16),
                                    (0.85, 0.55, 0.25), motion=ring_motion, name="ring"),
        _static(translated(box((0.6, 0.6, 0.6)), (-1.3, 0.3, 1.0)), (0.75, 0.75, 0.72), "box", crease_degrees=30),
    ]
    return ObjectAnimation(objects, name="tube", fps=fps, period_s=PERIOD_S)


#: built-in animations by name: callables taking ``fps=`` and returning an Animation
BUILTIN_ANIMATIONS = {"flag": flag_animation, "tube": tube_animation}


def get_animation(spec, *, fps=DEFAULT_FPS):
    """An :class:`Animation` from a built-in name, an Animation, or mesh files.

    Parameters
    ----------
    spec : str, Animation, or sequence of str/path
        A built-in animation (``flag``, ``tube``: :data:`hybridocc.animation.builtin.BUILTIN_ANIMATIONS`),
        an Animation (returned as is), or mesh files / glob patterns for
        :func:`load_mesh_sequence`.  A one-element sequence holding a built-in name counts as
        that name.
    fps : float, keyword-only; the built-ins' time step, a sequence's playback rate
    """
    if isinstance(spec, Animation):
        return spec
    try:
        items = [spec] if isinstance(spec, (str, os.PathLike, Scene)) else list(spec)
    except TypeError:
        raise ParameterError(f"cannot make an animation from {type(spec).__name__}") from None
    if not items:
        items = ["flag"]
    if len(items) == 1 and isinstance(items[0], str) and items[0] in BUILTIN_ANIMATIONS:
        animation = BUILTIN_ANIMATIONS[items[0]](fps=fps)
        animation.source = f"builtin:{items[0]}"  # rebuilt from its name and fps by frame_from_inputs
        return animation
    for item in items:
        if isinstance(item, str) and item in BUILTIN_ANIMATIONS:
            raise ParameterError(f"built-in animation {item!r} cannot be mixed with mesh files")
        if isinstance(item, (str, os.PathLike)) and not GLOB_MAGIC.search(os.fspath(item)) \
                and not os.path.exists(item) and not os.path.splitext(os.fspath(item))[1]:
            raise InputFileError(f"{os.fspath(item)!r} is neither a built-in animation "
                                 f"({', '.join(sorted(BUILTIN_ANIMATIONS))}) nor an existing mesh file")
    return load_mesh_sequence(items, fps=fps)
