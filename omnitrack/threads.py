"""One BLAS thread for the small dense products of calibration and of the scan kernel.

OpenBLAS (numpy's, and scipy's, which numba's ``np.dot`` calls) threads a product once its size passes a fixed
threshold; for the small matrices here the threads cost more than they save, and several ``--jobs`` workers would
oversubscribe the cores."""

from __future__ import annotations

import contextlib


def single_thread_blas():
    """A context manager limiting every loaded BLAS to one thread (a no-op without threadpoolctl, which
    scikit-learn installs)."""
    try:
        from threadpoolctl import threadpool_limits

        return threadpool_limits(1)
    except ImportError:  # pragma: no cover
        return contextlib.nullcontext()
