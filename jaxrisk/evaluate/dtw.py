"""Dynamic time warping between two paths (dtaidistance's C implementation).

Both paths are first resampled to ``points`` positions evenly spaced by arc length, so the
measure compares shapes, not speeds. Two numbers, both in centimetres:

- :func:`dtw_cm`, the paper's form: dtaidistance's multi-dimensional DTW,
  √(Σ over the optimal warping of ‖a_i − b_j‖²). It grows with the number of warping
  steps, so it is not a displacement;
- :func:`dtw_step_cm`, the mean per-step deviation: the mean of ‖a_i − b_j‖ over the
  same optimal warping — how far, on average, one path runs from the other.
"""

import numpy as np

from jaxrisk.evaluate.raters import resample


def _dtw_ndim():
    try:
        from dtaidistance import dtw_ndim
    except ImportError as err:  # an optional extra
        raise ImportError(
            "the trajectory protocol measures dynamic time warping with dtaidistance: "
            "pip install 'jaxrisk[eval]'"
        ) from err
    return dtw_ndim


def dtw_cm(a: np.ndarray, b: np.ndarray, points: int = 64, dims: int = 2) -> float:
    """DTW (cm) between paths ``a [T, ≥dims]`` and ``b [U, ≥dims]`` in their first ``dims``
    coordinates (2: the top view), each resampled to ``points`` by arc length."""
    a = resample(np.asarray(a, np.float64)[:, :dims], points)
    b = resample(np.asarray(b, np.float64)[:, :dims], points)
    return 100.0 * float(_dtw_ndim().distance(np.ascontiguousarray(a), np.ascontiguousarray(b)))


def dtw_step_cm(a: np.ndarray, b: np.ndarray, points: int = 64, dims: int = 2) -> float:
    """Mean per-step deviation (cm) along the optimal warping of :func:`dtw_cm`."""
    a = np.ascontiguousarray(resample(np.asarray(a, np.float64)[:, :dims], points))
    b = np.ascontiguousarray(resample(np.asarray(b, np.float64)[:, :dims], points))
    steps = np.asarray(_dtw_ndim().warping_path(a, b))
    return 100.0 * float(np.mean(np.linalg.norm(a[steps[:, 0]] - b[steps[:, 1]], axis=1)))


def best_share(values, share: float = 0.95) -> list[float]:
    """The lowest ``ceil(share · n)`` values (the paper's "best 95 %")."""
    values = sorted(float(v) for v in values)
    return values[: max(1, int(np.ceil(share * len(values))))] if values else []
