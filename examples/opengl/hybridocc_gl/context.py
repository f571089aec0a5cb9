"""Headless OpenGL 4.3 context through EGL, and a probe that says why there is none."""
import functools

GL_VERSION = 430


def create_context():
    """A standalone moderngl context on EGL (Mesa llvmpipe on a CPU machine, the GPU's driver elsewhere)."""
    import moderngl

    return moderngl.create_standalone_context(backend="egl", require=GL_VERSION)


@functools.lru_cache(maxsize=None)
def context_unavailable():
    """None if an OpenGL 4.3 EGL context with glClipControl can be created here, else the reason (one line)."""
    try:
        import moderngl  # noqa: F401
    except ImportError as exc:
        return f"moderngl is not installed ({exc}); pip install -e '.[gl]'"
    try:
        ctx = create_context()
    except Exception as exc:  # noqa: BLE001 - whatever EGL says, it is the reason to skip
        return (f"no OpenGL {GL_VERSION // 100}.{GL_VERSION % 100 // 10} EGL context: {type(exc).__name__}: "
                f"{str(exc).strip().splitlines()[0] if str(exc).strip() else ''} "
                "(needs libegl1 and libgl1-mesa-dri, or a GPU driver)")
    try:
        if ctx.version_code < 450 and "GL_ARB_clip_control" not in ctx.extensions:
            return f"the OpenGL driver ({ctx.info['GL_RENDERER']}) has no glClipControl (GL 4.5 / ARB_clip_control)"
    finally:
        ctx.release()
    return None
