"""Regenerate the small meshes in data/ (committed, so tests need no network).

    python data/make_data.py

    python data/make_data.py sky.hdr      # only the named files

* ``courtyard.glb`` -- a glTF scene graph: a floor, four pillars placed by node transforms,
  a lintel and a ball, with PBR base colours.  Exercises node transforms and material colours.
* ``tiles.glb`` -- a textured glTF: a 2 x 2 floor whose ``baseColorTexture`` is a 4 x 4 PNG
  checkerboard of terracotta (sRGB 200, 80, 40) and teal (sRGB 30, 150, 140) tiles, UVs in
  [0, 2] (no sampler: glTF's default REPEAT, so the board repeats twice per side), with a
  ``baseColorFactor`` of 1; and an untextured white ball.  Exercises textures
  (``hybridocc render --scene data/tiles.glb``).
* ``sky.hdr`` -- a Radiance RGBE lat-long probe, 128 x 64: hybridocc's built-in procedural sky
  with sun (``default_probe(128)``), written by OpenCV (RLE scanlines).  Exercises ``.hdr``
  probes (``hybridocc render --probe data/sky.hdr``).
"""
import sys
from pathlib import Path

import numpy as np
import trimesh

HERE = Path(__file__).resolve().parent


def coloured(mesh, rgb):
    mesh.visual = trimesh.visual.TextureVisuals(material=trimesh.visual.material.PBRMaterial(
        baseColorFactor=np.array([*rgb, 255], np.uint8)))
    return mesh


def courtyard():
    graph = trimesh.Scene()
    graph.add_geometry(coloured(trimesh.creation.box((4.0, 0.1, 4.0)), (200, 200, 190)), node_name="floor",
                       transform=trimesh.transformations.translation_matrix((0, -0.05, 0)))
    pillar = coloured(trimesh.creation.cylinder(radius=0.15, height=1.6, sections=24), (230, 220, 200))
    pillar.apply_transform(trimesh.transformations.rotation_matrix(-np.pi / 2, (1, 0, 0)))
    for i, (x, z) in enumerate([(-1.2, -1.2), (1.2, -1.2), (-1.2, 1.2), (1.2, 1.2)]):
        graph.add_geometry(pillar, node_name=f"pillar{i}", geom_name="pillar",
                           transform=trimesh.transformations.translation_matrix((x, 0.8, z)))
    graph.add_geometry(coloured(trimesh.creation.box((2.8, 0.2, 0.4)), (180, 120, 90)), node_name="lintel",
                       transform=trimesh.transformations.translation_matrix((0, 1.7, -1.2)))
    graph.add_geometry(coloured(trimesh.creation.icosphere(subdivisions=3, radius=0.45), (70, 110, 200)),
                       node_name="ball", transform=trimesh.transformations.translation_matrix((0.2, 0.45, 0.3)))
    return graph


TILE_COLOURS = ((200, 80, 40), (30, 150, 140))  # sRGB terracotta, teal


def tiles():
    from PIL import Image

    board = np.add.outer(np.arange(4), np.arange(4)) % 2
    pixels = np.asarray(TILE_COLOURS, np.uint8)[board]
    floor = trimesh.Trimesh([[-1, 0, 1], [1, 0, 1], [1, 0, -1], [-1, 0, -1]], [[0, 1, 2], [0, 2, 3]], process=False)
    floor.visual = trimesh.visual.TextureVisuals(uv=[[0, 0], [2, 0], [2, 2], [0, 2]],
                                                 material=trimesh.visual.material.PBRMaterial(
                                                     name="tiles", baseColorTexture=Image.fromarray(pixels)))
    graph = trimesh.Scene()
    graph.add_geometry(floor, node_name="floor")
    graph.add_geometry(coloured(trimesh.creation.icosphere(subdivisions=2, radius=0.3), (240, 240, 240)),
                       node_name="ball", transform=trimesh.transformations.translation_matrix((0.3, 0.3, -0.2)))
    return graph


def sky_hdr(path):
    import cv2

    from hybridocc.model.probe import default_probe

    rgb = default_probe(128).radiance
    if not cv2.imwrite(str(path), np.ascontiguousarray(rgb[..., ::-1])):  # OpenCV takes BGR
        raise SystemExit(f"cannot write {path}")


if __name__ == "__main__":
    names = sys.argv[1:] or ["courtyard.glb", "sky.hdr", "tiles.glb"]
    for name in names:
        if name == "courtyard.glb":
            courtyard().export(HERE / name)
        elif name == "tiles.glb":
            tiles().export(HERE / name)
        elif name == "sky.hdr":
            sky_hdr(HERE / name)
        else:
            raise SystemExit(f"unknown data file {name!r}")
        print("wrote", HERE / name)
