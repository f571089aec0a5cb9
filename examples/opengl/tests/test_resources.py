"""The client releases every GL object it creates: per pass, per scene, and on release().

A context proxy records every texture, buffer, vertex array and program the renderer creates;
a released moderngl object's ``mglo`` is an ``InvalidObject``.  After a frame only the current
scene's buffers and vertex arrays (and the programs) may be alive; another scene releases the
previous one's; ``release()`` releases everything.
"""
import moderngl
import numpy as np

from configurations import CONFIGS
from hybridocc_gl import Inputs, Renderer

CREATORS = ("texture", "buffer", "vertex_array", "program")


class RecordingContext:
    """A moderngl context whose creations are recorded in ``created`` (kind, object)."""

    def __init__(self, ctx):
        object.__setattr__(self, "_ctx", ctx)
        object.__setattr__(self, "created", [])

    def __getattr__(self, name):
        value = getattr(self._ctx, name)
        if name not in CREATORS:
            return value

        def create(*args, **kwargs):
            obj = value(*args, **kwargs)
            self.created.append((name, obj))
            return obj
        return create

    def __setattr__(self, name, value):
        setattr(self._ctx, name, value)


def alive(created):
    return [(kind, obj) for kind, obj in created if not isinstance(obj.mglo, moderngl.mgl.InvalidObject)]


def test_a_frame_leaves_only_the_scene_and_the_programs(gl_context, config_reference):
    ctx = RecordingContext(gl_context)
    renderer = Renderer(ctx)
    programs = len(ctx.created)
    assert programs and all(kind == "program" for kind, _ in ctx.created)
    inp = Inputs.from_export(config_reference(next(iter(CONFIGS))).inputs)
    renderer.render(inp)
    renderer.shadow_maps(inp, [0, 1])
    kinds = sorted(kind for kind, _ in alive(ctx.created[programs:]))
    assert kinds == ["buffer"] * 4 + ["vertex_array"] * 2, kinds  # 3 vertex buffers, 1 index buffer
    first_scene = alive(ctx.created[programs:])

    moved = Inputs.from_export(config_reference(next(iter(CONFIGS))).inputs)
    moved.vertices = np.ascontiguousarray(moved.vertices + np.float32(0.25))  # another scene, same sizes
    renderer.render(moved)
    assert not alive(first_scene), "the previous scene's buffers were not released"
    renderer.release()
    assert not alive(ctx.created), f"still alive after release(): {[k for k, _ in alive(ctx.created)]}"


def test_the_scene_cache_follows_the_contents_not_the_array_object(gl_context, config_reference):
    inp = Inputs.from_export(config_reference(next(iter(CONFIGS))).inputs)
    inp.vertices = np.array(inp.vertices)  # a writeable array of our own
    with Renderer(gl_context) as renderer:
        before = renderer.gbuffer(inp)["depth"]
        inp.vertices[:] = inp.vertices * np.float32(0.5)  # the same array, changed in place
        after = renderer.gbuffer(inp)["depth"]
    assert not np.array_equal(before, after), "the renderer drew the scene it had cached"
