"""The configurations the client is tested on: three scenes at two resolutions, and two that
cross the client's boundaries.

Sizes are small enough for Mesa llvmpipe on 2 shared cores.  The six scene x size
configurations have at most 32 lights (one batch of the default ``Renderer(batch_size=32)``)
and K = 16; the two boundary configurations (:data:`BOUNDARY`) have 40 lights, drawn in batches
of 16 (16 + 16 + 8: a batch size that does not divide the light count) and of 32 (32 + 8:
more lights than one default batch), with K = 12 and K = 24 SSAO samples.  Every map is exported
(``shadow_maps="all"``) so the lookup can be tested on the oracle's own maps.  The SSAO radius
is 10 % of the scene's bounding-box diagonal (the default 3 % is about a pixel at these sizes,
where AO is all ones and would test nothing), 25 % in the courtyard, whose open yard has little
concave detail: at 10 % a constant ``ao_raw`` would be over the threshold on only 0.36-0.72 %
of its pixels (uninformative, under 1 %), at 25 % on 1.25-1.9 % (measured with compare against
an all-ones image).
"""
from pathlib import Path

DATA = Path(__file__).resolve().parents[3] / "data"

SCENES = {
    "default": dict(scene="default", ssao_radius=0.94),
    "fins": dict(scene="fins", ssao_radius=0.42),
    # smooth shared-vertex normals (crease 180; the file has none, and the default is flat since
    # output format 4): normals that face away from the camera at silhouettes test face-camera
    "courtyard": dict(scene=str(DATA / "courtyard.glb"), ssao_radius=1.5, crease_angle=180.0),
}
SIZES = {
    "96x72": dict(width=96, height=72, lights=16, shadow_resolution=128, ssao_samples=16),
    "160x120": dict(width=160, height=120, lights=32, shadow_resolution=256, ssao_samples=16),
}
DEFAULT_BATCH = 32  # Renderer(batch_size=) of the scene x size configurations
BOUNDARY_SIZE = dict(width=96, height=72, lights=40, shadow_resolution=128)
BOUNDARY = {  # name -> (scene, settings, the Renderer's batch size)
    "default-40l-b16-k12": ("default", dict(BOUNDARY_SIZE, ssao_samples=12), 16),
    "courtyard-40l-b32-k24": ("courtyard", dict(BOUNDARY_SIZE, ssao_samples=24), 32),
}
#: every configuration: name -> (scene, settings, the Renderer's batch size)
CONFIGS = {**{f"{s}-{z}": (s, SIZES[z], DEFAULT_BATCH) for s in SCENES for z in SIZES}, **BOUNDARY}


def batch_size(name):
    """The Renderer batch size a configuration (or "edges") is tested with."""
    return CONFIGS[name][2] if name in CONFIGS else DEFAULT_BATCH


def reference(factory, name):
    """``hybridocc_reference`` (the plugin's fixture) of one of :data:`CONFIGS`."""
    scene, settings, _ = CONFIGS[name]
    fields = dict(SCENES[scene])
    return factory(scene=fields.pop("scene"), shadow_maps="all", **settings, **fields)


# --------------------------------------------------------------------------------------------
# "edges": squares whose edges run exactly through pixel centres, for the fill rule
# --------------------------------------------------------------------------------------------
EDGES_SIZE = dict(width=96, height=72, lights=4, shadow_resolution=64, ssao_samples=8)
BOX = ((-1.0, -1.0, -1.0), (1.0, 1.0, 1.0))


def _scene(vertices, faces, name):
    import numpy as np

    import hybridocc

    v = np.asarray(vertices, np.float32)
    n = np.zeros_like(v)
    n[:, 2] = 1.0
    return hybridocc.Scene(v, np.asarray(faces, np.int32), n, np.full_like(v, 0.5), name)


def _corners():
    """The 8 corners of BOX, held by zero-area triangles (which draw nothing): they fix the
    bounding box, so the automatic framing, without covering a pixel."""
    import itertools

    corners = [tuple(BOX[k][i] for i, k in enumerate(bits)) for bits in itertools.product((0, 1), repeat=3)]
    return corners, [(i, i, (i + 1) % 8) for i in range(8)]


def box_scene():
    corners, faces = _corners()
    return _scene(corners, faces + [(0, 1, 3)], "edges-box")  # one real face: a scene needs one


def edges_scene(camera):
    """Squares of 6 x 6 pixel centres, edges on pixel-centre rows and columns of ``camera``
    (the export of :func:`box_scene`: same box, same framing), at the view depth of the box's
    centre, facing the camera.  Each square's silhouette runs through 20 pixel centres; the
    fill rule decides which of them are covered."""
    import numpy as np

    par = camera.meta["parameters"]["camera"]
    w, h, p00, p11 = par["width"], par["height"], par["p00"], par["p11"]
    v2w = camera["camera_view_to_world"]
    d = float(np.linalg.norm(np.asarray(par["eye"]) - np.asarray(par["target"])))
    corners, faces = _corners()
    verts = list(corners)
    for r0 in range(h // 2 - 10, h // 2 + 6, 8):
        for c0 in range(w // 2 - 14, w // 2 + 10, 8):
            quad = []
            for r, c in ((r0, c0), (r0, c0 + 5), (r0 + 5, c0 + 5), (r0 + 5, c0)):
                xn, yn = 2.0 * (c + 0.5) / w - 1.0, 1.0 - 2.0 * (r + 0.5) / h
                view = np.array([xn * d / p00, yn * d / p11, -d, 1.0])
                quad.append(len(verts))
                verts.append(tuple(v2w @ view))
            faces += [(quad[0], quad[1], quad[2]), (quad[0], quad[2], quad[3])]
    scene = _scene(verts, faces, "edges")
    assert np.all(np.asarray(scene.bounds) == np.asarray(BOX, np.float32)), "the squares left the box"
    return scene


def edges_reference(factory):
    """``hybridocc_reference`` of the edges scene (two exports: the box alone gives the camera)."""
    camera = factory(scene=box_scene(), **EDGES_SIZE).inputs
    return factory(scene=edges_scene(camera), shadow_maps="all", **EDGES_SIZE)
