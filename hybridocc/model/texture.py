"""Base-colour textures: a linear RGB image and the sampler's wrap modes (docs/spec.md, "Textures").

A :class:`Texture` holds ``image`` (H, W, 3) float32 linear RGB in [0, 1] -- decoded from the
file's 8-bit sRGB values with the exact sRGB EOTF in float64, then rounded to float32; alpha is
ignored -- with row 0 the image file's top row, and the wrap modes ``wrap_s`` (along u, the
columns) and ``wrap_t`` (along v, the rows), each one of :data:`WRAP_MODES`.  UVs follow
trimesh's (OBJ / OpenGL) convention: v = 0 is the image's bottom edge (trimesh flips glTF's v).

A texture holds at most :data:`MAX_TEXTURE_PIXELS` texels (8192 x 8192): a texture file that
declares more is refused from its header, before it is decoded
(:mod:`hybridocc.model.texture_files`).
"""
from dataclasses import dataclass

import numpy as np

from ..colour import decode_srgb_codes
from ..errors import SceneError

#: wrap mode names and their kernel codes; the glTF sampler constants map onto them
WRAP_MODES = {"repeat": 0, "clamp": 1, "mirror": 2}
GLTF_WRAP = {10497: "repeat", 33071: "clamp", 33648: "mirror"}
#: the most texels one texture may hold, 2^26 = 8192 x 8192: 805 MB as float32 RGB, about 20 s
#: to decode from PNG; a file declaring more is refused before it is decoded
MAX_TEXTURE_PIXELS = 8192 * 8192


@dataclass(frozen=True, eq=False)
class Texture:
    """A decoded base-colour texture (see the module docstring)."""

    image: np.ndarray
    wrap_s: str = "repeat"
    wrap_t: str = "repeat"

    def __post_init__(self):
        shape = np.shape(self.image)
        if len(shape) == 3 and shape[0] * shape[1] > MAX_TEXTURE_PIXELS:  # before the float32 copy
            raise SceneError(f"texture image of {shape[1]} x {shape[0]} texels exceeds the limit of "
                             f"{MAX_TEXTURE_PIXELS} (8192 x 8192)")
        if np.iscomplexobj(self.image):  # float32 would drop the imaginary part silently
            raise SceneError("texture image values must be real numbers, got complex")
        img = np.array(self.image, np.float32, order="C", copy=True)  # its own: scenes keep their digest
        if img.ndim != 3 or img.shape[2] != 3 or img.shape[0] < 1 or img.shape[1] < 1:
            raise SceneError(f"texture image must be a non-empty (H, W, 3) array, got shape {np.shape(self.image)}")
        if not np.isfinite(img).all() or (img < 0).any() or (img > 1).any():
            raise SceneError("texture image values must lie in [0, 1]")
        for name in ("wrap_s", "wrap_t"):
            if getattr(self, name) not in WRAP_MODES:
                raise SceneError(f"texture {name} must be one of {sorted(WRAP_MODES)}, got {getattr(self, name)!r}")
        img.setflags(write=False)
        object.__setattr__(self, "image", img)

    def __repr__(self):
        h, w = self.image.shape[:2]
        return f"Texture({w}x{h}, wrap_s={self.wrap_s!r}, wrap_t={self.wrap_t!r})"


def texture_from_srgb8(pixels, wrap_s="repeat", wrap_t="repeat"):
    """A :class:`Texture` from (H, W, C>=3) uint8 sRGB pixels (C = 1 or 2: grey, repeated)."""
    p = np.asarray(pixels)
    if p.ndim == 2:
        p = p[..., None]
    if p.shape[2] < 3:
        p = np.repeat(p[..., :1], 3, axis=2)
    return Texture(decode_srgb_codes(p[..., :3]), wrap_s, wrap_t)
