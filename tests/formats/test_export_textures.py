"""The export of a textured scene (docs/oracle.md, docs/spec.md "Textures"): the UV layer and
the texture arrays reproduce the textured albedo bit for bit."""
from pathlib import Path

import numpy as np

from hybridocc.formats.export import export, load_export
from hybridocc.model.camera import Camera
from hybridocc.stages.raster import rasterize
from hybridocc.stages.texture import apply_textures

TILES = Path(__file__).resolve().parents[2] / "data" / "tiles.glb"


def test_textured_export_reproduces_albedo(tmp_path):
    cam = Camera((0.5, 2.5, 2.0), (0.0, 0.0, 0.0), width=48, height=36)
    meta = export(tmp_path / "x", scene=str(TILES), camera=cam, lights=4, shadow_resolution=64, ssao_samples=4)
    assert "uv" in meta["outputs"]
    for name in ("scene_uv", "scene_face_texture", "texture_wraps", "texture_0", "output_uv"):
        assert name in meta["arrays"] and meta["arrays"][name]["description"]
    ex = load_export(tmp_path / "x")
    ex.verify()
    assert ex["texture_wraps"].tolist() == [[0, 0]]  # tiles.glb has no sampler: REPEAT
    scene = ex.scene
    g = rasterize(scene, ex.camera, fill_rule=ex.settings.fill_rule)
    uv, albedo = apply_textures(scene, g.triangle_id, g.barycentrics, g.albedo)
    assert uv.tobytes() == ex["output_uv"].tobytes()
    assert albedo.tobytes() == ex["output_albedo"].tobytes()
    assert not np.array_equal(albedo, g.albedo)  # the texture really changed it
