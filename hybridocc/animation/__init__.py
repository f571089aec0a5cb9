"""Fully dynamic scenes: animations rendered frame by frame with nothing precomputed.

The paper's setting (WSCG 2009, Introduction) is a fully dynamic scene -- deformable,
non-manifold objects, no precomputation, no prior knowledge of the animation.  This module
is that setting's contract (docs/animation.md):

* An :class:`Animation` maps a frame index ``k`` (int >= 0) to a :class:`~hybridocc.model.scene.Scene`
  with :meth:`Animation.frame`.  Every frame of one animation has the same topology (the
  same ``faces``); vertex positions, normals (and, for mesh sequences, albedo) may change.
  Frame ``k`` is at time ``k / fps`` seconds.
* :class:`ObjectAnimation` composes :class:`AnimatedObject` s, each a rest mesh that may be
  deformed (``deform(t, rest_vertices)``, float64) and moved (``motion(t)``, a 4 x 4 affine
  matrix) per frame; :class:`MeshSequence` plays Scenes or mesh files of one topology
  (:func:`load_mesh_sequence`).  The built-in animations live in
  :mod:`hybridocc.animation.builtin` (``flag``, ``tube``).
* :func:`iter_render_animation` / :func:`render_animation` sample the light probe **once**
  (:func:`hybridocc.stages.sampling.sample_probe`) and then call :func:`hybridocc.pipeline.render`
  for each frame with that light list, one fixed camera and one set of settings.  Frame
  ``k`` of an animation is therefore bit-identical to ``render(animation.frame(k),
  light_list=lights, camera=camera, settings=settings)`` (the ``lights``, ``camera`` and
  ``settings`` stored in the frame's :class:`~hybridocc.pipeline.RenderResult`).
* What is reused between frames: only the light list.  ``render`` rebuilds the noise texture
  and SSAO kernels from the seed on each call (tiny, and the same every frame); everything
  that depends on geometry -- the G-buffer, the shadow frames refitted to *that frame's*
  bounding box, every shadow map, the SSAO -- is per-frame work, not precomputation.  No
  state is carried from one frame to the next, so frames can be rendered in any order.
* Camera: by default one camera for the whole animation, :func:`hybridocc.model.camera.frame_bounds`
  of the union of the rendered frames' bounding boxes (so frames are comparable); evaluating
  the poses for that box is the only look at other frames, and passing ``camera=`` skips it.
  Likewise ``ssao_radius=None`` becomes 3% of that union box's diagonal, fixed for all frames.
* :func:`write_animation` writes ``DIR/frame_KKKK/{buffers.exr, final.png, manifest.json}``
  (exactly :func:`hybridocc.formats.render.write_render`, each frame directory all or nothing) as
  frames are rendered, then ``DIR/preview.gif`` and ``DIR/animation.json`` together.

Every problem with the input raises a :class:`~hybridocc.errors.HybridoccError` subclass
before anything is written.  The library prints nothing; ``progress`` callbacks report.
"""
from .builtin import BUILTIN_ANIMATIONS, get_animation
from .model import (DEFAULT_FPS, AnimatedObject, Animation, ObjectAnimation, apply_affine, compose, rotation_matrix,
                    transform_normals, translation_matrix)
from .render import animation_camera, frame_from_inputs, iter_render_animation, render_animation
from .sequences import MeshSequence, load_mesh_sequence

__all__ = ["Animation", "AnimatedObject", "ObjectAnimation", "MeshSequence", "load_mesh_sequence", "get_animation",
           "BUILTIN_ANIMATIONS", "DEFAULT_FPS", "iter_render_animation", "render_animation", "animation_camera",
           "frame_from_inputs", "apply_affine", "compose", "rotation_matrix", "transform_normals",
           "translation_matrix"]
