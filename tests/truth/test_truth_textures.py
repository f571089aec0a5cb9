"""The truth of a textured scene shades with the same textured albedo as the render."""
from pathlib import Path

import numpy as np

import hybridocc as ho
from hybridocc.model.scene import load_scene
from hybridocc.truth import render_truth

TILES = Path(__file__).resolve().parents[2] / "data" / "tiles.glb"


def test_truth_uses_the_textured_albedo():
    scene = load_scene(TILES)
    cam = ho.Camera((0.5, 2.5, 2.0), (0.0, 0.0, 0.0), width=24, height=18)
    truth = render_truth(scene, camera=cam, level="lights", lights=4)
    render = ho.render(scene, camera=cam, lights=4, shadow_resolution=64, ssao_samples=4)
    assert np.array_equal(truth.buffers["albedo"], render.buffers["albedo"])
    flat = render.buffers["triangle_id"] >= 0
    assert len(np.unique(render.buffers["albedo"][flat][:, 0])) > 10  # textured, not per-vertex
