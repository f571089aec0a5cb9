"""Built-in scenes for the accuracy study (benchmarks/accuracy.py, notebooks/paper_figures.ipynb).

``fins``: thin occluders that show **light bleeding** (paper, Fig. 1): a row of thin vertical
fins and a thin low roof plate standing on a ground plane.  A shadow-map test sits
``b_l = texel_size (shadow_bias + (sqrt(2)/2 + noise_radius) tan theta_l)`` behind the
occluder's front (docs/spec.md, "Global pass"), so a receiver that lies less than ``b_l``
behind a lit occluder surface along the light -- the ground at the foot of a fin on its shadow
side, the ground under the low plate -- is wrongly lit, and the more so the coarser the map
and the larger the noise.  Dimensions (world units, +Y up; the sun of the default probe comes
from azimuth 40 deg, elevation 50 deg, i.e. from -Z/+X, and shadows fall towards +Z/-X, which
is towards the default camera):

* ground: a 3 x 3 square at y = 0 (albedo 0.7), 24 x 24 cells;
* fins: ``FIN_COUNT`` = 6 boxes ``FIN_LENGTH`` = 1.3 long (x), ``FIN_THICKNESS`` = 0.02 thick
  (z), ``FIN_HEIGHT`` = 0.2 high, ``FIN_SPACING`` = 0.3 apart along z, centred at
  ``FIN_CENTRE`` = (x, z) = (-0.55, -0.35) (albedo 0.8);
* plate: a ``PLATE_SIDE`` = 0.9 square box, 0.02 thick, whose underside is ``PLATE_GAP`` = 0.05
  above the ground, centred at ``PLATE_CENTRE`` = (0.75, -0.2), on 4 posts 0.03 wide
  (albedo 0.75).

About 1300 triangles.  With 128^2 shadow maps about 10 % of the covered pixels bleed (their
shadow-map visibility exceeds the exact one by more than 0.05, 128 lights of the default
probe), with 1024^2 0.8 % (benchmarks/results/accuracy.md).

Same conventions as :mod:`hybridocc.model.scene` (flat float32/int32 arrays, double-sided
triangles).  ``STUDY_SCENES`` maps names to constructors; :func:`hybridocc.truth.render_truth`
knows them by name through the registry of :mod:`hybridocc.scenes`.
"""

from ..model.scene import concatenate_parts, mesh_part
from .build import grid
from .primitives import box, translated

FIN_THICKNESS = 0.02
FIN_HEIGHT = 0.2
FIN_LENGTH = 1.3
FIN_SPACING = 0.3
FIN_COUNT = 6
FIN_CENTRE = (-0.55, -0.35)
PLATE_SIDE = 0.9
PLATE_GAP = 0.05
PLATE_CENTRE = (0.75, -0.2)
POST_SIDE = 0.03


def fins_scene(*, fin_thickness=FIN_THICKNESS, plate_gap=PLATE_GAP, ground=3.0, ground_cells=24):
    """The thin-occluder scene (see the module docstring).

    Parameters
    ----------
    fin_thickness : float, thickness of the fins and of the plate
    plate_gap : float, height of the plate's underside above the ground
    ground : float, side of the ground square
    ground_cells : int, cells per side of the ground grid

    Returns
    -------
    Scene named "fins"
    """
    parts = [mesh_part(grid(ground_cells, ground_cells, ground, ground), (0.7, 0.7, 0.7))]
    fx, fz = FIN_CENTRE
    for k in range(FIN_COUNT):  # fins across the sun's shadow direction
        fin = box((FIN_LENGTH, FIN_HEIGHT, fin_thickness))
        z = fz + FIN_SPACING * (k - (FIN_COUNT - 1) / 2)
        parts.append(mesh_part(translated(fin, (fx, FIN_HEIGHT / 2, z)), (0.8, 0.8, 0.8), crease_degrees=30))
    cx, cz = PLATE_CENTRE
    plate = box((PLATE_SIDE, fin_thickness, PLATE_SIDE))
    parts.append(mesh_part(translated(plate, (cx, plate_gap + fin_thickness / 2, cz)), (0.75, 0.75, 0.75),
                       crease_degrees=30))
    half = PLATE_SIDE / 2 - POST_SIDE
    for sx in (-half, half):
        for sz in (-half, half):
            post = box((POST_SIDE, plate_gap, POST_SIDE))
            parts.append(mesh_part(translated(post, (cx + sx, plate_gap / 2, cz + sz)), (0.75, 0.75, 0.75),
                               crease_degrees=30))
    return concatenate_parts(parts, "fins")


STUDY_SCENES = {"fins": fins_scene}

__all__ = ["fins_scene", "STUDY_SCENES", "FIN_THICKNESS", "PLATE_GAP"]
