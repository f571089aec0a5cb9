"""Ground truth: direct lighting from the probe with exact visibility, by ray casting (Embree).

The reference the hybrid method (shadow-mapped lights x SSAO) is measured against.  Same
scene, camera, probe and G-buffer as :func:`hybridocc.render`; only the visibility term (and,
at level "probe", the light discretisation) differs.  Needs the optional dependency
``embreex`` (``pip install 'hybridocc[truth]'``); without it every function that casts rays
raises :class:`TruthDependencyError` (a :class:`~hybridocc.errors.HybridoccError`).

Contract (docs/truth.md)
------------------------
Per covered pixel of ``rasterize(scene, camera)``:

* ``p`` = the **interpolated** world position ``(b0 v0 + b1 v1) + b2 v2`` (float64) of the
  covering triangle at the pixel centre (the G-buffer's barycentrics), not the depth
  reconstruction;
* ``n`` = the G-buffer normal turned towards the camera exactly as the global pass does
  (:func:`hybridocc.stages.shading.face_camera` with the reconstructed position), so shading cosines
  are bit-identical to :func:`hybridocc.shade_global`;
* shadow rays start at ``o = p + eps g``, with ``g`` the unit geometric normal of the covering
  triangle turned to the camera's side and ``eps = ray_offset`` (default
  ``RAY_OFFSET_FRACTION`` = 1e-4 of the scene's bounding-box diagonal); ``V(p, w) = 0`` when
  Embree reports any triangle along ``o + t w``, ``t > 0`` (double-sided, every triangle of the
  scene, nothing culled), else 1.  A light below the triangle's own plane (possible where the
  smooth shading normal still faces it) is therefore blocked by the surface itself: the exact
  answer for the faceted geometry.

**Level "lights"** (a): the same N lights as hybridocc (``sample_probe(probe, N)``),
``global = albedo / pi x sum_l E_l max(0, n.d_l) V(p, d_l)``, accumulated in float64 in light
index order with the very expressions of the global pass; ``visibility`` is the
luminance-weighted visible cosine fraction as there.  Where every light is visible to both,
truth and hybridocc agree bit for bit.  This isolates the shadow-map error.

**Level "probe"** (b): the probe itself, ``E(p) = sum_t L_t int_{cell t} max(0, n.w) V(p, w) dw``
over the probe's texel cells (the piecewise-constant probe of :func:`hybridocc.model.probe.lookup`),
estimated per pixel with M **stratified importance samples**: texels are ordered by the
Fibonacci cell (``STRATA_CELLS`` = 1024 cells, :func:`hybridocc.stages.sampling.texel_owners`) that
owns them, then row-major; the CDF of the luminance power ``Y(L_t) Omega_t`` in that order is
cut into M equal strata and sample j takes the texel at ``(j + xi_j) / M`` of it; inside the
texel the direction is uniform in solid angle (lat-long: uniform in phi and cos theta; angular
map: uniform over the texel's square of the image, weighted by the midpoint solid angle like
:func:`hybridocc.stages.sampling.probe_integral`).  The estimate
``E_rgb = (P_Y / M) sum_j (L_t / Y(L_t)) max(0, n.w_j) V(p, w_j)`` with
``P_Y = sum_t Y(L_t) Omega_t`` is unbiased.  ``repeats`` independent stratifications are
averaged; their spread gives the per-pixel standard error (the ``stderr`` buffer and
``stats["relative_stderr"]``).  With ``tolerance``, M doubles until the relative standard
error falls below it.

All random numbers are ``hash_unit(seed, pixel, (repeat << 32) | j, TRUTH_STREAM + k)`` (the
counter-based hash of :mod:`hybridocc._jit`), so results do not depend on batch size or
thread count.  Ray batches hold at most ``ray_batch`` rays (default 2**20: about 30 MiB of
buffers at level "lights", 75 MiB at level "probe"), or one pixel's rays if that is more,
split over ``numba.get_num_threads()`` threads calling Embree's ``run``.

Outputs: the layers of :data:`hybridocc.pipeline.LAYERS` -- ``final`` = ``global`` (direct
lighting, no local part), ``visibility``, ``ao`` = ``ao_raw`` = 1, and ``depth``, ``normal``,
``albedo``, ``position`` (the depth reconstruction, as hybridocc writes it), ``triangle_id``
copied from the G-buffer -- so ``hybridocc compare`` works between a render and a truth; plus
``unshadowed`` (the same estimate with V = 1) and ``stderr`` (level "probe"; 0 for "lights").
"""
from ..errors import TruthDependencyError
from .lights_level import shade_lights_exact, unshadowed_global
from .metrics import error_metrics
from .probe_level import shade_probe_exact
from .raycast import RayCaster, SurfacePoints, default_ray_offset, surface_points
from .render import EXTRA_LAYERS, LEVELS, TruthResult, TruthSettings, render_truth

__all__ = ["TruthSettings", "TruthResult", "TruthDependencyError", "RayCaster", "SurfacePoints", "LEVELS",
           "EXTRA_LAYERS", "render_truth", "surface_points", "default_ray_offset", "shade_lights_exact",
           "shade_probe_exact", "unshadowed_global", "error_metrics"]
