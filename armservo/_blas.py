"""One BLAS thread for the servo's small-matrix work.

The servo's matrices are small (a few hundred samples x tens of markers). A multi-threaded
BLAS splits such products across cores and, when the cores are busy (two sweep workers, a
simulation beside the control loop), its threads wait on each other: measured with
``armservo bench`` at 16 markers while a sweep ran, the step median was 6.3 ms with the
default two OpenBLAS threads and 3.3 ms with one. The commands and pools of this package run
with one BLAS thread per process.
"""

from __future__ import annotations

from threadpoolctl import threadpool_limits


def single_threaded_blas() -> threadpool_limits:
    """Limit BLAS to one thread in this process, until the returned object's
    ``restore_original_limits()`` (it is also a context manager). Also a pool initializer."""
    return threadpool_limits(limits=1, user_api="blas")
