"""The fits run their linear algebra on one BLAS thread and restore the setting after."""

from __future__ import annotations

from threadpoolctl import ThreadpoolController, threadpool_limits

from pedloc.solvers.threads import single_threaded_blas


def _blas_threads() -> list[int]:
    return [lib.num_threads for lib in ThreadpoolController().lib_controllers
            if lib.user_api == "blas"]


def test_one_thread_inside_and_the_setting_restored_after() -> None:
    with threadpool_limits(limits=2, user_api="blas"):
        before = _blas_threads()
        with single_threaded_blas():
            assert _blas_threads() == [1] * len(before)
        assert _blas_threads() == before
