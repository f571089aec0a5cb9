"""Numba helpers shared by the screen-space passes: a pixel's linear view depth and view-space
position from its NDC depth, the same operations for the global pass's receivers
(:mod:`._shading_kernels`) and for the local part's samples (:mod:`._ssao_kernels`), so both
reconstruct the same bits (docs/ssao.md, section 5, "View-space reconstruction").
"""
from .._jit import ngjit


@ngjit
def view_depth(z_ndc, near, far):
    """Linear view depth ``d = -z_view`` of an NDC depth; background (exactly 1.0) -> ``far``.

    Same operations as :func:`hybridocc.model.camera.view_depth_from_ndc` (so the same bits) except
    that the background is pinned to ``far`` exactly instead of ``near*far/(far-(far-near))``.
    """
    if z_ndc == 1.0:
        return far
    return near * far / (far - z_ndc * (far - near))


@ngjit
def view_position(row, col, z_ndc, width, height, p00, p11, near, far):
    """View-space point of pixel (row, col): its centre ray through the inverse projection.

    ``p00 = P[0, 0]`` and ``p11 = P[1, 1]`` of the camera's projection; returns (x, y, z).
    """
    d = view_depth(z_ndc, near, far)
    x_ndc = 2.0 * (col + 0.5) / width - 1.0
    y_ndc = 1.0 - 2.0 * (row + 0.5) / height  # window rows go down, NDC y goes up
    return x_ndc * d / p00, y_ndc * d / p11, -d
