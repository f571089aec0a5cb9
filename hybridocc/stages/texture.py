"""Base-colour textures in the G-buffer (contract: docs/spec.md, "Textures").

For a scene with textures (:class:`hybridocc.model.texture.Texture`):

* the ``uv`` layer (H, W, 2) float32 is :func:`hybridocc.stages.raster.interpolate` of the
  scene's per-vertex UVs (TEXCOORD_0) with the G-buffer's stored barycentrics -- perspective
  correct, since those weights are; 0 on background and on untextured faces;
* at every pixel whose face has a texture, the texture is sampled at that float32 UV by one
  rule (bilinear, texel centres at +0.5, the texture's wrap modes, no mip-mapping; kernel
  ``_texture_kernels.sample_bilinear``), and the albedo becomes
  ``f32(f64(interpolated albedo) x f64(sample))`` per channel;
* other pixels keep the interpolated albedo bit for bit, and a scene without textures is not
  touched at all.

So an oracle reproduces the textured albedo from the exported ``output_uv``, ``triangle_id``,
the pre-texture albedo it interpolates itself, ``scene_face_texture`` and the texture arrays.
"""
from dataclasses import replace

import numpy as np

from ..errors import ParameterError
from ..model.scene import Scene
from ..model.texture import WRAP_MODES
from . import _texture_kernels as K
from .raster import interpolate


def sample_texture(texture, uv):
    """Bilinear samples (P, 3) float64 of ``texture`` at ``uv`` (P, 2) (see the module docstring)."""
    uv = np.ascontiguousarray(uv, np.float32).reshape(-1, 2)
    if not np.isfinite(uv).all():
        raise ParameterError("texture coordinates (UVs) must be finite")
    out = np.zeros((len(uv), 3), np.float64)
    K.sample_bilinear(uv, texture.image, WRAP_MODES[texture.wrap_s], WRAP_MODES[texture.wrap_t], out)
    return out


def apply_textures(scene, triangle_id, barycentrics, albedo):
    """The ``uv`` layer and the textured albedo of a G-buffer; ``(None, albedo)`` untextured."""
    if not isinstance(scene, Scene):
        raise ParameterError(f"scene must be a hybridocc.Scene, got {type(scene).__name__}")
    if not scene.textures:
        return None, albedo
    uv = interpolate(scene.uv, scene.faces, triangle_id, barycentrics)
    face_tex = np.where(triangle_id >= 0, scene.face_texture[np.maximum(triangle_id, 0)], -1)
    uv[face_tex < 0] = 0.0
    out = np.array(albedo, np.float32)
    for k, texture in enumerate(scene.textures):
        mask = face_tex == k
        if mask.any():
            sample = sample_texture(texture, uv[mask])
            out[mask] = (out[mask].astype(np.float64) * sample).astype(np.float32)
    return np.ascontiguousarray(uv), np.ascontiguousarray(out)


def textured_gbuffer(scene, gbuffer):
    """``(gbuffer, uv)``: the G-buffer with the textured albedo and the ``uv`` layer; an untextured
    scene's G-buffer comes back as it is, with ``uv`` None."""
    uv, albedo = apply_textures(scene, gbuffer.triangle_id, gbuffer.barycentrics, gbuffer.albedo)
    return (gbuffer, None) if uv is None else (replace(gbuffer, albedo=albedo), uv)
