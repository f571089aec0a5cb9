"""Error metrics of an image against a reference (shared by benchmarks/accuracy.py and the notebook)."""
import numpy as np

from ..errors import ParameterError


def error_metrics(image, reference, *, mask=None):
    """Errors of ``image`` against ``reference`` (linear RGB, (H, W, 3)).

    rel_rmse : ``sqrt(mean (x - y)^2) / sqrt(mean y^2)`` over the pixels of ``mask`` (default:
        pixels where either image is non-zero), all channels
    mae : ``mean |x - y|`` there, in linear radiance units
    rel_mae : ``mae / mean |y|``
    ssim : :func:`skimage.metrics.structural_similarity` of the whole RGB images
        (``channel_axis=2``, ``data_range`` = the reference's maximum), or of the mask's
        bounding box when ``mask`` is given

    Returns
    -------
    dict of str to float
    """
    from skimage.metrics import structural_similarity

    x = np.asarray(image, np.float64)
    y = np.asarray(reference, np.float64)
    if x.shape != y.shape or x.ndim != 3:
        raise ParameterError(f"cannot compare images of shapes {x.shape} and {y.shape}")
    if mask is None:
        mask = (x != 0).any(axis=2) | (y != 0).any(axis=2)
    mask = np.asarray(mask, bool)
    if not mask.any():
        return {"rel_rmse": float("nan"), "mae": float("nan"), "rel_mae": float("nan"), "ssim": float("nan"),
                "pixels": 0}
    d = (x - y)[mask]
    ref = y[mask]
    rms_ref = float(np.sqrt(np.mean(ref * ref)))
    mae = float(np.mean(np.abs(d)))
    rows, cols = np.nonzero(mask)
    box = (slice(rows.min(), rows.max() + 1), slice(cols.min(), cols.max() + 1))
    xb, yb = x[box], y[box]
    data_range = float(y.max()) if y.max() > 0 else 1.0
    if min(xb.shape[:2]) >= 7:
        ssim = float(structural_similarity(xb, yb, channel_axis=2, data_range=data_range))
    else:
        ssim = float("nan")
    return {"rel_rmse": float(np.sqrt(np.mean(d * d))) / rms_ref if rms_ref > 0 else float("nan"), "mae": mae,
            "rel_mae": mae / float(np.mean(np.abs(ref))) if np.any(ref) else float("nan"), "ssim": ssim,
            "pixels": int(mask.sum())}
