"""hybridocc's own primitives (hybridocc/scenes/primitives.py): properties derived from geometry,
not from the code -- closed and oriented surfaces, Euler characteristics, vertices on the
analytic surface, signed volumes against the analytic ones -- and a digest of their bytes."""
import ast
import hashlib
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from hybridocc.errors import ParameterError
from hybridocc.scenes import primitives as prim

REPO = Path(__file__).resolve().parents[2]


def signed_volume(mesh):
    """sum over faces of a . (b x c) / 6: the enclosed volume, positive for outward faces."""
    tri = np.asarray(mesh.vertices, np.float64)[mesh.faces]
    return float(np.einsum("ij,ij->i", tri[:, 0], np.cross(tri[:, 1], tri[:, 2])).sum() / 6.0)


def directed_edges(faces):
    f = np.asarray(faces)
    return np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])


def euler_characteristic(mesh):
    edges = np.sort(directed_edges(mesh.faces), axis=1)
    return len(np.unique(mesh.faces)) - len(np.unique(edges, axis=0)) + len(mesh.faces)


def assert_closed_and_oriented(mesh):
    """Every undirected edge in exactly two faces, every directed edge in exactly one: a closed
    surface whose neighbouring faces agree on their winding."""
    directed = directed_edges(mesh.faces)
    _, counts = np.unique(directed, axis=0, return_counts=True)
    assert counts.max() == 1, "a directed edge is used twice: neighbouring faces disagree on winding"
    _, counts = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
    assert (counts == 2).all(), f"edges used by {sorted(set(counts.tolist()) - {2})} faces: not closed"
    assert len(np.unique(mesh.faces)) == len(mesh.vertices), "a vertex on no face"


def outward_fraction(mesh, centre_of):
    """Fraction of faces whose normal points away from ``centre_of(face centroids)``."""
    tri = np.asarray(mesh.vertices)[mesh.faces]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    centroid = tri.mean(axis=1)
    return float((np.einsum("ij,ij->i", normal, centroid - centre_of(centroid)) > 0).mean())


GENUS0 = {"icosahedron": lambda: prim.icosahedron(), "icosphere3": lambda: prim.icosphere(3, 0.7),
          "cylinder40": lambda: prim.cylinder(0.055, 0.6, 40), "cylinder3": lambda: prim.cylinder(1.0, 2.0, 3),
          "box": lambda: prim.box((0.25, 1.1, 0.5))}


@pytest.mark.parametrize("make", list(GENUS0.values()), ids=list(GENUS0))
def test_genus_zero_primitives_are_closed_oriented_spheres(make):
    mesh = make()
    assert mesh.vertices.dtype == np.float64 and mesh.faces.dtype == np.int64
    assert_closed_and_oriented(mesh)
    assert euler_characteristic(mesh) == 2
    assert signed_volume(mesh) > 0


def test_torus_is_a_closed_oriented_genus_one_surface_with_outward_faces():
    mesh = prim.torus(0.75, 0.22, 128, 48)
    assert_closed_and_oriented(mesh)
    assert euler_characteristic(mesh) == 0
    assert len(mesh.vertices) == 128 * 48 and len(mesh.faces) == 2 * 128 * 48

    def tube_centre(p):  # the nearest point of the centre circle (radius 0.75 in the XY plane)
        rho = np.hypot(p[:, 0], p[:, 1])
        return np.stack([0.75 * p[:, 0] / rho, 0.75 * p[:, 1] / rho, 0 * rho], 1)
    assert outward_fraction(mesh, tube_centre) == 1.0


def test_torus_vertices_lie_on_the_tube_circle_and_its_volume_is_2_pi2_R_r2():
    big, small = 0.5, 0.14
    mesh = prim.torus(big, small, 96, 32)
    v = mesh.vertices
    distance = np.hypot(np.hypot(v[:, 0], v[:, 1]) - big, v[:, 2])  # from the tube's centre circle
    assert np.abs(distance - small).max() < 1e-15
    exact = 2.0 * math.pi ** 2 * big * small ** 2
    # the polyhedral torus: its section is the inscribed 32-gon, swept by a 96-gon; both
    # shrink the volume by about (1 - sin(2 pi / n) n / (2 pi)) ~ (2 pi / n)^2 / 6
    shrink = (2 * math.pi / 32) ** 2 / 6 + (2 * math.pi / 96) ** 2 / 6
    assert abs(signed_volume(mesh) / exact - (1 - shrink)) < 0.02 * shrink  # measured: 0.0024 * shrink


def test_icosphere_counts_radius_and_outward_faces():
    for s in range(5):
        mesh = prim.icosphere(s, 0.9)
        assert len(mesh.faces) == 20 * 4 ** s and len(mesh.vertices) == 10 * 4 ** s + 2
        r = np.sqrt(np.einsum("ij,ij->i", mesh.vertices, mesh.vertices))
        assert np.abs(r - 0.9).max() <= 4 * np.finfo(np.float64).eps
        assert outward_fraction(mesh, lambda c: 0 * c) == 1.0


def test_icosphere_volume_grows_towards_the_ball_by_a_factor_of_about_four_per_level():
    """An inscribed polyhedron lies inside the ball; each subdivision quarters the gap (its
    faces' sagitta, hence the missing volume, scales with the edge length squared)."""
    ball = 4.0 / 3.0 * math.pi * 2.0 ** 3
    gaps = [ball - signed_volume(prim.icosphere(s, 2.0)) for s in range(6)]
    assert all(g > 0 for g in gaps)
    ratios = [a / b for a, b in zip(gaps, gaps[1:])]
    assert all(3.5 < q < 4.1 for q in ratios[1:]), ratios  # measured: 3.74, 3.93, 3.98, 4.00
    assert gaps[5] / ball < 2e-3


def test_icosphere_keeps_the_coarser_level_and_splits_face_k_into_4k_to_4k_plus_3():
    """The documented vertex and face order: level s's vertices begin with level s-1's, and the
    four children of a face have its corners at their first places and midpoints elsewhere."""
    coarse, fine = prim.icosphere(2, 1.0), prim.icosphere(3, 1.0)
    assert np.array_equal(fine.vertices[:len(coarse.vertices)], coarse.vertices)
    children = fine.faces.reshape(-1, 4, 3)
    assert np.array_equal(children[:, :3, 0], coarse.faces)  # a, b, c lead their children
    corner = children[:, :3, :]
    midpoint_ids = corner[:, :, 1:]
    assert (midpoint_ids >= len(coarse.vertices)).all()
    a, b = coarse.vertices[coarse.faces[:, 0]], coarse.vertices[coarse.faces[:, 1]]
    ab = fine.vertices[children[:, 0, 1]]
    expected = (a + b) / np.linalg.norm(a + b, axis=1)[:, None]  # the midpoint, on the sphere
    assert np.abs(ab - expected).max() < 1e-15


def test_cylinder_geometry_and_volume_of_the_inscribed_prism():
    r, h, n = 0.3, 1.7, 7
    mesh = prim.cylinder(r, h, n)
    assert len(mesh.vertices) == 2 * n + 2 and len(mesh.faces) == 4 * n
    ring = mesh.vertices[:2 * n]
    assert np.abs(np.hypot(ring[:, 0], ring[:, 1]) - r).max() < 1e-15
    assert set(mesh.vertices[:, 2].tolist()) == {-h / 2, h / 2}
    prism = n / 2 * r * r * math.sin(2 * math.pi / n) * h  # regular n-gon area x height
    assert signed_volume(mesh) == pytest.approx(prism, rel=1e-12)
    caps = mesh.faces[2 * n:]
    tri = mesh.vertices[caps]
    normal_z = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]
    assert (normal_z[:n] < 0).all() and (normal_z[n:] > 0).all()  # bottom faces -Z, top +Z


def test_box_corners_and_exact_volume():
    w, h, d = 0.25, 1.1, 0.5
    mesh = prim.box((w, h, d))
    assert len(mesh.vertices) == 8 and len(mesh.faces) == 12
    assert sorted(map(tuple, np.abs(mesh.vertices).tolist())) == [(w / 2, h / 2, d / 2)] * 8
    assert signed_volume(mesh) == pytest.approx(w * h * d, rel=1e-15)
    assert outward_fraction(mesh, lambda c: 0 * c) == 1.0


def test_rotations_are_right_handed_and_compose_applies_right_to_left():
    quarter = prim.rotation_matrix((0.0, 0.0, 2.0), 0.5 * math.pi)
    assert np.allclose(prim.apply_affine(quarter, [[1.0, 0.0, 0.0]]), [[0.0, 1.0, 0.0]], atol=1e-16)
    z_to_y = prim.rotation_matrix((1.0, 0.0, 0.0), -0.5 * math.pi)
    assert np.allclose(prim.apply_affine(z_to_y, [[0.0, 0.0, 1.0]]), [[0.0, 1.0, 0.0]], atol=1e-16)
    m = prim.compose(prim.translation_matrix((1.0, 2.0, 3.0)), quarter)  # rotate, then move
    assert np.allclose(prim.apply_affine(m, [[1.0, 0.0, 0.0]]), [[1.0, 3.0, 3.0]], atol=1e-15)
    moved = prim.transformed(prim.box((1.0, 2.0, 3.0)), m)  # a rigid motion keeps the volume
    assert signed_volume(moved) == pytest.approx(6.0, rel=1e-14)


@pytest.mark.parametrize("call", [lambda: prim.icosphere(-1), lambda: prim.icosphere(2, 0.0),
                                  lambda: prim.torus(0.2, 0.3), lambda: prim.torus(1.0, 0.2, 2, 8),
                                  lambda: prim.cylinder(1.0, -1.0), lambda: prim.cylinder(1.0, 1.0, 2.5),
                                  lambda: prim.box((1.0, 2.0)), lambda: prim.box((1.0, math.nan, 1.0)),
                                  lambda: prim.box("abc"), lambda: prim.rotation_matrix((0, 0, 0), 1.0)])
def test_bad_parameters_are_parameter_errors(call):
    with pytest.raises(ParameterError):
        call()


def digest(mesh):
    return hashlib.sha256(np.ascontiguousarray(mesh.vertices, "<f8").tobytes()
                          + np.ascontiguousarray(mesh.faces, "<i8").tobytes()).hexdigest()[:16]


#: the bytes of every generator as the built-in scenes use it; a change here changes output bits
#: (bump OUTPUT_FORMAT_VERSION in hybridocc/pipeline.py and regenerate the golden digests)
PINNED = {
    "icosphere(5, 0.9)": (lambda: prim.icosphere(5, 0.9), "73240467ff40552d"),
    "torus(0.75, 0.22, 128, 48)": (lambda: prim.torus(0.75, 0.22, 128, 48), "add480118201f93e"),
    "cylinder(0.055, 0.6, 40)": (lambda: prim.cylinder(0.055, 0.6, 40), "882f7f322c20e225"),
    "box(0.25, 1.1, 0.5)": (lambda: prim.box((0.25, 1.1, 0.5)), "01ffd09cd06d242d"),
    "pillar": (lambda: prim.translated(prim.transformed(prim.cylinder(0.055, 0.6, 40), prim.compose(
        prim.rotation_matrix((1.0, 0.0, 0.0), -0.5 * math.pi))), (0.75, 0.3, 0.65)), "760678f46f4fb4be"),
}


@pytest.mark.parametrize("name", list(PINNED))
def test_generator_bytes_are_pinned(name):
    make, expected = PINNED[name]
    assert digest(make()) == expected


BUILDERS = [REPO / "hybridocc" / "scenes", REPO / "hybridocc" / "animation"]


def trimesh_geometry_uses(path):
    """``trimesh.creation`` / ``trimesh.transformations`` named in a module (imports or attributes)."""
    found = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found += [a.name for a in node.names if a.name.startswith(("trimesh.creation", "trimesh.transformations"))]
        elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("trimesh"):
            found += [f"{node.module}.{a.name}" for a in node.names
                      if f"{node.module}.{a.name}".startswith(("trimesh.creation", "trimesh.transformations"))]
        elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "trimesh" \
                and node.attr in ("creation", "transformations"):
            found.append(f"trimesh.{node.attr}")
    return found


def test_no_built_in_scene_or_animation_module_uses_trimesh_geometry():
    uses = {str(p.relative_to(REPO)): trimesh_geometry_uses(p) for folder in BUILDERS for p in sorted(folder.glob("*.py"))}
    assert len(uses) > 5  # the scan sees the modules
    assert {k: v for k, v in uses.items() if v} == {}


def test_building_every_built_in_scene_and_animation_imports_no_trimesh(tmp_path):
    """The stronger form: a process that builds them all (no scene cache) never loads trimesh."""
    code = ("import sys\nfrom hybridocc.scenes import BUILTIN_SCENES\nfrom hybridocc.animation import get_animation\n"
            "[build() for build in BUILTIN_SCENES.values()]\n"
            "[get_animation(name).frame(5) for name in ('flag', 'tube')]\n"
            "print('trimesh' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=REPO)
    assert out.stdout.strip().splitlines()[-1] == "False"
