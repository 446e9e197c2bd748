"""One BLAS thread for the small dense numerics of identification and design.

The matrices here are small (a few hundred states at most): a second OpenBLAS thread gains
little on them and, on a loaded machine, its threads wait for each other (the subspace
method's threaded SVD of a 250 x 750 block took 1.8 s instead of 0.05 s on one thread, two
cores at load average 5; an H-infinity design 39 s instead of 3 s). One thread also makes the
results independent of the thread count: the order of the sums is that of one thread, so a
design is the same bits on every machine load (with two threads the shipped H-infinity
design came out 3e-6 apart).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any, TypeVar

from threadpoolctl import threadpool_limits  # type: ignore[import-untyped]

F = TypeVar("F", bound=Callable[..., Any])


def one_blas_thread(function: F) -> F:
    """Run ``function`` with one BLAS thread (every loaded OpenBLAS copy, numpy's and scipy's);
    the setting before the call is restored after it."""

    @functools.wraps(function)
    def limited(*args: Any, **kwargs: Any) -> Any:
        with threadpool_limits(limits=1, user_api="blas"):
            return function(*args, **kwargs)

    return limited  # type: ignore[return-value]
