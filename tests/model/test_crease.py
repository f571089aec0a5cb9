"""Crease splitting (hybridocc/model/crease.py): trimesh's groups, an order free of CPU ties."""
import numpy as np
import pytest
import trimesh

import hybridocc as ho
from hybridocc.model import crease


def triangles(vertices, faces):
    """The set of triangles as tuples of vertex coordinates, independent of any numbering."""
    return sorted(tuple(map(tuple, np.asarray(vertices)[f])) for f in np.asarray(faces))


@pytest.mark.parametrize("mesh", [trimesh.creation.box((1.0, 2.0, 3.0)),
                                  trimesh.creation.cylinder(radius=0.3, height=1.0, sections=7),
                                  trimesh.creation.icosphere(subdivisions=1),
                                  trimesh.creation.annulus(0.2, 0.5, 0.3, sections=9)], ids=["box", "cyl7", "ico1", "annulus"])
def test_same_groups_and_triangles_as_trimesh_smooth_shade(mesh):
    theirs = trimesh.graph.smooth_shade(mesh, angle=np.radians(30), facet_minarea=None)
    v, f = crease.crease_split(mesh, 30)
    assert len(v) == len(theirs.vertices) and len(f) == len(mesh.faces)
    assert triangles(v, f) == triangles(theirs.vertices, theirs.faces)
    groups = crease.groups(mesh.vertices, mesh.faces, 30.0)
    if groups is not None:
        assert [sorted(g.tolist()) for g in groups] == [sorted(np.asarray(c).tolist())
                                                       for c in theirs.metadata["original_components"]]


@pytest.mark.parametrize("mesh", [trimesh.creation.cylinder(radius=0.3, height=1.0, sections=7),
                                  trimesh.creation.box((0.25, 1.1, 0.5)),  # a layout once kept in trimesh's order
                                  trimesh.creation.cylinder(radius=0.055, height=0.6, sections=40)],
                         ids=["cyl7", "trimesh-box", "trimesh-cyl40"])
def test_every_group_keeps_its_faces_ascending(mesh):
    v, f = crease.crease_split(mesh, 30)
    groups = crease.groups(mesh.vertices, mesh.faces, 30.0)
    # each output face is the input face of the same rank in the concatenated ascending groups
    order = np.concatenate(groups)
    assert all(np.array_equal(g, np.sort(g)) for g in groups)
    for k in range(len(order)):
        assert np.array_equal(v[f[k]], np.asarray(mesh.vertices, np.float64)[mesh.faces[order[k]]])


@pytest.mark.parametrize("angle", [0, 180, -5, float("nan"), "30", True])
def test_bad_crease_angles_are_refused(angle):
    with pytest.raises(ho.ParameterError, match="crease angle"):
        crease.crease_split(trimesh.creation.box(), angle)


def test_faces_with_a_non_manifold_edge_are_not_joined_across_it():
    # three triangles on one edge (0, 1): no pair is adjacent through it
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    f = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    assert crease.face_adjacency(f, len(v)).shape == (0, 2)


def test_the_source_of_every_new_vertex_is_the_original_at_its_position():
    mesh = trimesh.creation.cylinder(radius=0.3, height=1.0, sections=9)
    v, f, source = crease.crease_split(mesh, 30, return_source=True)
    assert len(source) == len(v) and np.array_equal(v, np.asarray(mesh.vertices, np.float64)[source])
    assert len(v) > len(mesh.vertices)  # the caps were split off
