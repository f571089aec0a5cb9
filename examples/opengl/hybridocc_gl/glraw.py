"""The few OpenGL entry points moderngl does not wrap, called through ctypes.

moderngl's depth textures are 24-bit (GL_DEPTH_COMPONENT24) and it has no depth texture
arrays, no per-layer framebuffer attachment and no glClipControl.  This client needs float32
depth (GL_DEPTH_COMPONENT32F) for the G-buffer's depth test and for the shadow maps, one
texture-array layer per light, and the Direct3D conventions of the spec (window origin at the
top-left, NDC depth in [0, 1]), so those calls go to the driver directly: the function
pointers come from ``eglGetProcAddress`` of the EGL library the context was created with, and
act on the context that moderngl made current.
"""
import ctypes
import ctypes.util

import numpy as np

GL_TEXTURE_2D = 0x0DE1
GL_TEXTURE_2D_ARRAY = 0x8C1A
GL_TEXTURE_MIN_FILTER = 0x2801
GL_TEXTURE_MAG_FILTER = 0x2800
GL_TEXTURE_COMPARE_MODE = 0x884C
GL_TEXTURE_COMPARE_FUNC = 0x884D
GL_TEXTURE_WRAP_S = 0x2802
GL_TEXTURE_WRAP_T = 0x2803
GL_COMPARE_REF_TO_TEXTURE = 0x884E
GL_LEQUAL = 0x0203
GL_CLAMP_TO_EDGE = 0x812F
GL_LINEAR = 0x2601
GL_NEAREST = 0x2600
GL_NONE = 0
GL_DEPTH_COMPONENT = 0x1902
GL_DEPTH_COMPONENT16 = 0x81A5
GL_DEPTH_COMPONENT32F = 0x8CAC
GL_FLOAT = 0x1406
GL_FRAMEBUFFER = 0x8D40
GL_DEPTH_ATTACHMENT = 0x8D00
GL_COLOR_ATTACHMENT0 = 0x8CE0
GL_FRAMEBUFFER_COMPLETE = 0x8CD5
GL_UPPER_LEFT = 0x8CA2
GL_LOWER_LEFT = 0x8CA1
GL_ZERO_TO_ONE = 0x935F
GL_TEXTURE0 = 0x84C0
GL_DEPTH = 0x1801
GL_COLOR = 0x1800
GL_PACK_ALIGNMENT = 0x0D05
GL_UNPACK_ALIGNMENT = 0x0CF5

_u = ctypes.c_uint
_i = ctypes.c_int
_p = ctypes.c_void_p
_SIGNATURES = {
    "glGenTextures": (None, _i, ctypes.POINTER(_u)),
    "glDeleteTextures": (None, _i, ctypes.POINTER(_u)),
    "glBindTexture": (None, _u, _u),
    "glActiveTexture": (None, _u),
    "glTexImage2D": (None, _u, _i, _i, _i, _i, _i, _u, _u, _p),
    "glTexImage3D": (None, _u, _i, _i, _i, _i, _i, _i, _u, _u, _p),
    "glTexSubImage3D": (None, _u, _i, _i, _i, _i, _i, _i, _i, _u, _u, _p),
    "glTexParameteri": (None, _u, _u, _i),
    "glGetTexImage": (None, _u, _i, _u, _u, _p),
    "glGenFramebuffers": (None, _i, ctypes.POINTER(_u)),
    "glDeleteFramebuffers": (None, _i, ctypes.POINTER(_u)),
    "glBindFramebuffer": (None, _u, _u),
    "glFramebufferTexture2D": (None, _u, _u, _u, _u, _i),
    "glFramebufferTextureLayer": (None, _u, _u, _u, _i, _i),
    "glDrawBuffers": (None, _i, ctypes.POINTER(_u)),
    "glDrawBuffer": (None, _u),
    "glReadBuffer": (None, _u),
    "glCheckFramebufferStatus": (_u, _u),
    "glClipControl": (None, _u, _u),
    "glClearBufferfv": (None, _u, _i, ctypes.POINTER(ctypes.c_float)),
    "glClearBufferiv": (None, _u, _i, ctypes.POINTER(_i)),
    "glPixelStorei": (None, _u, _i),
    "glGetError": (_u,),
    "glFinish": (None,),
}


class GL:
    """Function table bound to the current context (create it after the moderngl context)."""

    def __init__(self):
        name = ctypes.util.find_library("EGL") or "libEGL.so.1"
        egl = ctypes.CDLL(name)
        egl.eglGetProcAddress.restype = ctypes.c_void_p
        egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
        for fn, (res, *args) in _SIGNATURES.items():
            address = egl.eglGetProcAddress(fn.encode())
            if not address:
                raise RuntimeError(f"the OpenGL driver has no {fn}")
            setattr(self, fn, ctypes.CFUNCTYPE(res, *args)(address))

    def check(self, what):
        err = self.glGetError()
        if err:
            raise RuntimeError(f"OpenGL error 0x{err:04x} after {what}")

    # ---------------------------------------------------------------- objects
    def gen_texture(self):
        t = _u()
        self.glGenTextures(1, ctypes.byref(t))
        return t.value

    def delete_texture(self, tex):
        t = _u(tex)
        self.glDeleteTextures(1, ctypes.byref(t))

    def gen_framebuffer(self):
        f = _u()
        self.glGenFramebuffers(1, ctypes.byref(f))
        return f.value

    def delete_framebuffer(self, fbo):
        f = _u(fbo)
        self.glDeleteFramebuffers(1, ctypes.byref(f))

    def _nearest(self, target):
        self.glTexParameteri(target, GL_TEXTURE_MIN_FILTER, GL_NEAREST)
        self.glTexParameteri(target, GL_TEXTURE_MAG_FILTER, GL_NEAREST)
        self.glTexParameteri(target, GL_TEXTURE_COMPARE_MODE, GL_NONE)

    def depth_texture(self, width, height, internal=GL_DEPTH_COMPONENT32F):
        tex = self.gen_texture()
        self.glBindTexture(GL_TEXTURE_2D, tex)
        self.glTexImage2D(GL_TEXTURE_2D, 0, internal, width, height, 0, GL_DEPTH_COMPONENT, GL_FLOAT, None)
        self._nearest(GL_TEXTURE_2D)
        self.glBindTexture(GL_TEXTURE_2D, 0)
        self.check("creating a depth texture")
        return tex

    def depth_texture_array(self, size, layers, internal=GL_DEPTH_COMPONENT32F):
        tex = self.gen_texture()
        self.glBindTexture(GL_TEXTURE_2D_ARRAY, tex)
        self.glTexImage3D(GL_TEXTURE_2D_ARRAY, 0, internal, size, size, layers, 0, GL_DEPTH_COMPONENT, GL_FLOAT, None)
        self._nearest(GL_TEXTURE_2D_ARRAY)
        self.glBindTexture(GL_TEXTURE_2D_ARRAY, 0)
        self.check("creating a depth texture array")
        return tex

    def hardware_pcf(self, tex):
        """Seeded bug ``shadow_hardware_pcf``: a depth texture array sampled as a shadow sampler,
        GL_LINEAR with GL_COMPARE_REF_TO_TEXTURE (LEQUAL: lit where ref <= stored), which
        filters the four nearest comparisons bilinearly instead of the spec's nearest texel."""
        self.glBindTexture(GL_TEXTURE_2D_ARRAY, tex)
        for name, value in ((GL_TEXTURE_MIN_FILTER, GL_LINEAR), (GL_TEXTURE_MAG_FILTER, GL_LINEAR),
                            (GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE), (GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE),
                            (GL_TEXTURE_COMPARE_MODE, GL_COMPARE_REF_TO_TEXTURE), (GL_TEXTURE_COMPARE_FUNC, GL_LEQUAL)):
            self.glTexParameteri(GL_TEXTURE_2D_ARRAY, name, value)
        self.glBindTexture(GL_TEXTURE_2D_ARRAY, 0)
        self.check("setting hardware PCF")

    def write_layers(self, tex, maps):
        """Upload (B, R, R) float32 depths into layers 0..B-1 of a depth texture array."""
        maps = np.ascontiguousarray(maps, np.float32)
        b, r, _ = maps.shape
        self.glBindTexture(GL_TEXTURE_2D_ARRAY, tex)
        self.glPixelStorei(GL_UNPACK_ALIGNMENT, 1)
        self.glTexSubImage3D(GL_TEXTURE_2D_ARRAY, 0, 0, 0, 0, r, r, b, GL_DEPTH_COMPONENT, GL_FLOAT,
                             maps.ctypes.data_as(ctypes.c_void_p))
        self.glBindTexture(GL_TEXTURE_2D_ARRAY, 0)
        self.check("uploading shadow maps")

    def read_layers(self, tex, size, layers):
        """(layers, R, R) float32 depths of a depth texture array (memory row 0 first)."""
        out = np.empty((layers, size, size), np.float32)
        self.glBindTexture(GL_TEXTURE_2D_ARRAY, tex)
        self.glPixelStorei(GL_PACK_ALIGNMENT, 1)
        self.glGetTexImage(GL_TEXTURE_2D_ARRAY, 0, GL_DEPTH_COMPONENT, GL_FLOAT, out.ctypes.data_as(ctypes.c_void_p))
        self.glBindTexture(GL_TEXTURE_2D_ARRAY, 0)
        self.check("reading shadow maps")
        return out

    def framebuffer(self, colors=(), depth=None, depth_layer=None):
        """A framebuffer of 2-D colour textures (GL names) and a depth texture or array layer."""
        fbo = self.gen_framebuffer()
        self.glBindFramebuffer(GL_FRAMEBUFFER, fbo)
        for k, tex in enumerate(colors):
            self.glFramebufferTexture2D(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0 + k, GL_TEXTURE_2D, tex, 0)
        if depth is not None:
            if depth_layer is None:
                self.glFramebufferTexture2D(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_TEXTURE_2D, depth, 0)
            else:
                self.glFramebufferTextureLayer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, depth, 0, depth_layer)
        if colors:
            bufs = (_u * len(colors))(*[GL_COLOR_ATTACHMENT0 + k for k in range(len(colors))])
            self.glDrawBuffers(len(colors), bufs)
        else:
            self.glDrawBuffer(GL_NONE)
            self.glReadBuffer(GL_NONE)
        status = self.glCheckFramebufferStatus(GL_FRAMEBUFFER)
        if status != GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError(f"framebuffer incomplete: 0x{status:04x}")
        self.check("creating a framebuffer")
        return fbo

    def clear_color(self, index, value):
        if isinstance(value[0], int):
            self.glClearBufferiv(GL_COLOR, index, (_i * 4)(*value))
        else:
            self.glClearBufferfv(GL_COLOR, index, (ctypes.c_float * 4)(*value))

    def clear_depth(self, value=1.0):
        self.glClearBufferfv(GL_DEPTH, 0, (ctypes.c_float * 1)(value))

    def bind_texture_array(self, unit, tex):
        self.glActiveTexture(GL_TEXTURE0 + unit)
        self.glBindTexture(GL_TEXTURE_2D_ARRAY, tex)
        self.glActiveTexture(GL_TEXTURE0)
