"""Run small linear algebra on one thread.

A fit works on 3-vectors and matrices of a few hundred rows: a multi-threaded BLAS gains
nothing there, and its worker threads spin against every other process on the machine
(the paper method ran three times slower on a busy two-core machine, burning three
times the CPU). The methods therefore limit BLAS to one thread for the duration of a
fit, and give the previous setting back afterwards.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache

from threadpoolctl import ThreadpoolController

__all__ = ["single_threaded_blas"]


@lru_cache(maxsize=1)
def _controller() -> ThreadpoolController:
    # Built on first use, after numpy and scipy have loaded their BLAS libraries.
    import scipy.linalg  # noqa: F401  (loads scipy's own BLAS, if it bundles one)

    return ThreadpoolController()


@contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Limit every loaded BLAS to one thread inside the ``with`` block (~25 µs)."""
    with _controller().limit(limits=1, user_api="blas"):
        yield
