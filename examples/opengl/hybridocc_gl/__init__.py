"""hybridocc_gl: hybrid self shadowing in OpenGL 4.3 (moderngl, headless EGL), written from hybridocc's spec.

    from hybridocc_gl import Inputs, Renderer
    inp = Inputs.from_export(hybridocc.load_export("oracle/"))   # `hybridocc export --shadow-maps all`
    frame = Renderer(bugs=()).render(inp)                         # every layer, host float32 arrays

Seeded bugs for testing the oracle: :data:`BUGS`; ``HYBRIDOCC_GL_BUG=name[,name]`` seeds them in
every Renderer created without ``bugs=``.
"""
import os

from .context import GL_VERSION, context_unavailable, create_context
from .pipeline import BUG_CLASSES, BUGS, Inputs, Renderer as _Renderer


class Renderer(_Renderer):
    __doc__ = _Renderer.__doc__

    def __init__(self, ctx=None, *, bugs=None, batch_size=32):
        if bugs is None:
            bugs = [b for b in os.environ.get("HYBRIDOCC_GL_BUG", "").split(",") if b]
        super().__init__(ctx, bugs=bugs, batch_size=batch_size)


__all__ = ["BUG_CLASSES", "BUGS", "GL_VERSION", "Inputs", "Renderer", "context_unavailable", "create_context"]
