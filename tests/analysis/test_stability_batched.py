"""The batched K_max scan and the one-thread BLAS blocks of stability.py (issue #22)."""

import control
import numpy as np
import pytest
from threadpoolctl import threadpool_info

from powerassist.analysis import stability as st


def _reference_k_max(L, k_hi=1e6, n_scan=400, rtol=1e-6):
    """The scan as it was before issue #22: one eigenvalue call per gain."""
    fixed = st.fixed_modes(L)

    def unstable(k):
        return st.loop_growth(L, k, fixed) >= 0.0

    ks = np.concatenate([[0.0], np.logspace(-4, np.log10(k_hi), n_scan)])
    ok = not unstable(0.0)
    # a classification: a marginal L (a pole on the boundary) has growth 0 up to eigenvalue
    # rounding (~1e-15); 1e-9 separates it from a really unstable one
    if not ok and (st.loop_growth(L, 0.0, fixed) > 1e-9 or unstable(ks[1])):
        return 0.0, False
    prev = 0.0
    for k in ks[1:]:
        if unstable(k):
            lo, hi = prev, k
            while hi - lo > rtol * hi:
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
            return 0.5 * (lo + hi), ok
        prev = k
    return float("inf"), ok


def _loops():
    rng = np.random.default_rng(22)
    out = []
    for i in range(12):
        n = 3 + i % 5
        A = rng.normal(size=(n, n))
        A *= 0.9 / max(abs(np.linalg.eigvals(A)))  # stable, then some marginal and unstable
        if i % 4 == 1:
            A[0, :], A[:, 0], A[0, 0] = 0.0, 0.0, 1.0  # an unobservable integrator (a fixed mode)
        if i % 4 == 2:
            A *= 1.2
        B, C = rng.normal(size=(n, 1)), rng.normal(size=(1, n))
        if i % 4 == 1:
            C[0, 0] = 0.0
        out.append(control.ss(A, B, C, rng.normal(size=(1, 1)) * (i % 2), 1e-3))
    out.append(control.ss([[-2.0]], [[1.0]], [[1.0]], [[0.0]]))  # continuous, no K_max
    out.append(control.ss([[0.5, 1.0], [0.0, 1.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], 0.1))
    return out


@pytest.mark.parametrize("i", range(14))
def test_batched_scan_is_the_one_gain_scan_bit_for_bit(i):
    L = _loops()[i]
    assert st.stable_gain_limit(L) == _reference_k_max(L)  # the same LAPACK calls: exact
    fixed = st.fixed_modes(L)
    ks = np.asarray([0.0, 1e-3, 0.7, 3.0, 40.0])
    got = st._growth_of(L, fixed)(ks)
    assert got.tolist() == [st.loop_growth(L, k, fixed) for k in ks]


def _blas_threads():
    return {i["filepath"]: i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}


def test_small_linalg_holds_blas_to_one_thread_and_restores():
    import scipy.linalg  # noqa: F401  (both OpenBLAS libraries loaded)

    before = _blas_threads()
    with st.small_linalg():
        assert set(_blas_threads().values()) == {1}
    assert _blas_threads() == before


def test_small_linalg_off(monkeypatch):
    monkeypatch.setattr(st, "SMALL_LINALG_THREADS", None)
    before = _blas_threads()
    with st.small_linalg():
        assert _blas_threads() == before


def test_small_linalg_nested_blocks_restore_once():
    import scipy.linalg  # noqa: F401

    before = _blas_threads()
    with st.small_linalg():
        with st.small_linalg():
            pass
        assert set(_blas_threads().values()) == {1}  # the inner exit leaves the outer's limit
    assert _blas_threads() == before
