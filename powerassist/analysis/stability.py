"""Frequency-domain stability tools for a loop ``L``, any python-control model.

The convention is negative feedback around ``L``: ``y = L u`` and ``u = -K y`` (``K = 1`` is the
loop itself; :func:`powerassist.analysis.loops.open_loop` gives ``L`` at any connection of a
diagram in this convention). ``L`` is discrete-time (``dt > 0``, the unit circle) or continuous
(``dt = 0``, the imaginary axis). Tools, SISO first:

- :func:`stable_gain_limit`: the largest ``K_max`` such that the loop is stable for every
  constant gain in ``[0, K_max)``, from the closed-loop eigenvalues (exact, also when ``L`` is
  itself unstable, where a Bode gain margin is meaningless);
- :func:`margins_from_response`: gain and phase margins (python-control on the response data);
- :func:`disk_margins`: python-control's disk margins, SISO or MIMO;
- :func:`circle_criterion`: absolute stability for *any* time-varying gain ``K(t)`` in a sector
  ``[k1, k2]``; python-control has none, so it is implemented on the frequency response;
- :func:`describing_function_check`: limit-cycle candidates of a static nonlinearity in the loop,
  with python-control's describing-function tools.

References
----------
H. K. Khalil, *Nonlinear Systems*, 3rd ed., Thm. 7.1 (circle criterion) and Sec. 7.2
(describing functions); the discrete-time circle criterion is the same condition on the unit
circle (Haddad & Bernstein, 1994). P. Seiler, A. Packard, P. Gahinet, "An introduction to
disk margins", IEEE Control Systems Magazine 40(5), 2020.
"""

from __future__ import annotations

import threading
from contextlib import contextmanager
from dataclasses import dataclass

import control
import numpy as np

#: BLAS threads for the small dense linear algebra of the analyses (:func:`small_linalg`):
#: 1, or None to leave the BLAS libraries' own thread counts (``benchmarks/bench_analyze.py``
#: measures both).
SMALL_LINALG_THREADS: int | None = 1
_THREADPOOLS = None
_LIMIT_LOCK = threading.Lock()
_LIMIT = {"depth": 0, "limiter": None}


@contextmanager
def small_linalg():
    """Within the block (or the decorated function) BLAS runs on :data:`SMALL_LINALG_THREADS`.

    The matrices of a loop analysis are small (tens of states): OpenBLAS' threads cost more to
    start and to synchronise than they save. Measured (issue #22, CPU time, load ~8): 40
    velocities of ``analyze("low", validate=False)`` took 4.04 s with OpenBLAS' 2 threads and
    2.42 s with 1 (median of 3). Uses threadpoolctl (one ``ThreadpoolController``, made at the
    first use: ~20 us a block); large work outside these blocks keeps its threads. Nested and
    concurrent blocks share one limit: the first to enter sets it, the last to leave restores
    the libraries' own thread counts.
    """
    global _THREADPOOLS
    n = SMALL_LINALG_THREADS
    if n is None:
        yield
        return
    with _LIMIT_LOCK:
        if _LIMIT["depth"] == 0:
            if _THREADPOOLS is None:
                import scipy.linalg  # noqa: F401  (scipy's own OpenBLAS, before the controller)
                from threadpoolctl import ThreadpoolController

                _THREADPOOLS = ThreadpoolController()
            _LIMIT["limiter"] = _THREADPOOLS.limit(limits=n, user_api="blas")
        _LIMIT["depth"] += 1
    try:
        yield
    finally:
        with _LIMIT_LOCK:
            _LIMIT["depth"] -= 1
            if _LIMIT["depth"] == 0:
                _LIMIT.pop("limiter").restore_original_limits()
                _LIMIT["limiter"] = None


def _abcd(L):
    sys = L if isinstance(L, control.StateSpace) else control.ss(L)  # no copy on the hot path
    return np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C), np.asarray(sys.D)


def spectral_radius(A: np.ndarray) -> float:
    """Largest eigenvalue magnitude (discrete-time stability iff < 1)."""
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


#: Threshold of the fixed-mode test (:func:`fixed_mode_structure`): a mode is fixed when the
#: PBH matrix ``[A - lam I; C]`` (or ``[A - lam I, B]``) has a singular value at most this, in
#: the balanced, normalised data (``|A|_F = |B|_F = |C|_F = 1``). Why 2.6e-13:
#:
#: - the test measures a backward error: ``sigma_min([A - lam I; C])`` is the distance from
#:   ``(A, C)`` to a pair for which ``lam`` is an unobservable eigenvalue (Paige 1981), and an
#:   SVD computes it to ``~ n u |M|`` absolute (``u`` = 2.2e-16, ``n <= 30``: < 1e-14) whatever
#:   the conditioning of the eigenvectors. The eigenvector test it replaces (``|C v|`` for the
#:   computed eigenvector ``v``) carries the eigenvector's error ``u |A| / gap`` instead: 9.5e-11
#:   to 3.4e-10 on the high-friction VD-TG loops against its threshold 1e-9, and it missed
#:   defective fixed modes (the delay chains' Jordan blocks at z = 0) altogether;
#: - measured (2026-12-24) on every loop of ``fspac_stability`` (both apparatus, 12 and 40
#:   velocities, ``L`` and the VD-TG closed loops: 320 loops), ``vdtg_design --quick``'s
#:   certificate (260), ``fspac_arm``'s quick and full grids (106) and the loops of the
#:   ``tests/analysis`` files (321): the singular values classified fixed are <= 1.1e-14
#:   (vdtg_design 9.4e-15, arm 7.1e-16, the toy loops 3.6e-16), the smallest classified not
#:   fixed >= 6.3e-12 (a movable slow mode 3.7e-4 from the door angle's z = 1 in a
#:   ``tests/analysis/test_design`` certificate loop; fspac_stability 1.1e-11, vdtg_design
#:   3.9e-11, arm 3.5e-11): a gap of 570. The threshold is its geometric mean, 24x from each
#:   class, where rounding on another CPU or BLAS moves each value by ~1e-15 (``n u``) and a
#:   balancing factor flipped by rounding by at most 2x.
FIXED_MODE_TOL = 2.6e-13
#: The largest radius of an eigenvalue's error disc in the cluster test (normalised by
#: ``|A|_F``): ``u^(1/3)``, the spread of a three-sample Jordan block (a delay chain) perturbed
#: by rounding. Eigenvalue ``i``'s disc has radius ``min(kappa_i n u, this)`` (``kappa_i`` its
#: condition number); eigenvalues whose discs overlap are one cluster, tested at its mean,
#: which is accurate to ``~ u |A|`` where a defective cluster's members are not. Distinct
#: well-conditioned eigenvalues stay apart however close (the door angle's z = 1 and a slow
#: mode 1.7e-7 from it, normalised, in the door loops).
FIXED_MODE_CLUSTER = float(np.finfo(float).eps ** (1 / 3))
#: A mode both uncontrollable and unobservable: the cosine between its left-uncontrollable and
#: right-unobservable subspaces (measured on the loops above: >= 1.4e-4 for such modes, <= 3.7e-13
#: otherwise).
_BOTH_COSINE = 1e-6


def _balance(A, B, C, sweeps: int = 30) -> np.ndarray:
    """Diagonal state scaling ``d`` (powers of 2: exact) that balances the rows of ``[A B]``
    against the columns of ``[A; C]`` (Osborne's iteration, with ``B`` and ``C`` first scaled to
    ``|A|_F``): the PBH singular values then weigh every state alike, not by its units."""
    n = A.shape[0]
    nA = np.linalg.norm(A) or 1.0
    nb, nc = np.linalg.norm(B), np.linalg.norm(C)
    M = np.abs(A) ** 2
    np.fill_diagonal(M, 0.0)
    rb = np.sum(np.abs(B) ** 2, axis=1) * ((nA / nb) ** 2 if nb else 0.0)
    cc = np.sum(np.abs(C) ** 2, axis=0) * ((nA / nc) ** 2 if nc else 0.0)
    d = np.ones(n)
    for _ in range(sweeps):
        changed = False
        for i in range(n):
            # row i of D^-1 A D scales by 1/d_i, column i by d_i (squared norms)
            r = (M[i] @ (d * d)) / d[i] ** 2 + rb[i] / d[i] ** 2
            c = (M[:, i] @ (1.0 / (d * d))) * d[i] ** 2 + cc[i] * d[i] ** 2
            if r == 0.0 or c == 0.0:
                continue
            f = 2.0 ** np.round(0.25 * np.log2(r / c))
            if f != 1.0 and r / f**2 + c * f**2 < 0.95 * (r + c):
                d[i] *= f
                changed = True
        if not changed:
            break
    return d


def _clusters(lam: np.ndarray, radius: np.ndarray) -> list[np.ndarray]:
    """Index groups of ``lam`` whose error discs (``radius``) overlap (single linkage)."""
    n = len(lam)
    lab = np.arange(n)
    for i in range(n):
        near = np.abs(lam[i + 1 :] - lam[i]) <= radius[i] + radius[i + 1 :]
        for j in np.nonzero(near)[0] + i + 1:
            lab[lab == lab[j]] = lab[i]
    return [np.nonzero(lab == g)[0] for g in np.unique(lab)]


def _eigen_radii(a: np.ndarray):
    """Eigenvalues of ``a`` and the radii of their error discs: ``min(kappa n u, cap)``."""
    import scipy.linalg

    n = a.shape[0]
    lam, W, V = scipy.linalg.eig(a, left=True, right=True)
    cos = np.abs(np.sum(W.conj() * V, axis=0)) / (
        np.linalg.norm(W, axis=0) * np.linalg.norm(V, axis=0)
    )
    u = np.finfo(float).eps
    with np.errstate(divide="ignore"):
        radius = np.minimum(n * u / cos, FIXED_MODE_CLUSTER)
    return lam, radius


def _null_chain(a, c, lam, m: int, tol: float, seen: list) -> np.ndarray:
    """Orthonormal basis of the unobservable generalised eigenspace of ``(a, c)`` at ``lam``.

    ``V_1 = null [c; a - lam I]`` (the unobservable eigenvectors), ``V_k+1 = null [c; (I - V_k
    V_k^H)(a - lam I)]`` (``c x = 0`` and ``(a - lam I) x`` in ``V_k``: a Jordan chain that the
    output never sees), until it stops growing or reaches the cluster's size ``m``; each null
    space from an SVD, its singular values against ``tol``. ``seen`` collects ``(largest value
    classified null, smallest not)`` of every decision.
    """
    n = a.shape[0]
    S = a - lam * np.eye(n)
    V = np.zeros((n, 0), dtype=S.dtype)
    while True:
        M = np.vstack([c.astype(S.dtype), S - V @ (V.conj().T @ S)])
        _, sv, Vh = np.linalg.svd(M)
        sv = sv[:n]
        k = int(np.sum(sv <= tol))
        seen.append((float(sv[n - k]) if k else 0.0, float(sv[n - k - 1]) if k < n else np.inf))
        if k <= V.shape[1] or k > m:
            return V
        V = Vh[n - k :].conj().T
        if k == m:
            return V


@dataclass(frozen=True)
class FixedModeStructure:
    """The modes of ``(A, B, C)`` that no output feedback moves, and the subspaces that hold them.

    Attributes
    ----------
    modes : numpy.ndarray
        The fixed modes (complex; each cluster's mean, repeated by its count): unobservable or
        uncontrollable.
    unobservable : numpy.ndarray
        ``n x k`` real orthonormal basis of the unobservable subspace (A-invariant, in ker C).
    uncontrollable : numpy.ndarray
        ``n x j`` real basis of the left-uncontrollable vectors orthogonal to ``unobservable``
        (``w^T B = 0``, A^T-invariant): the uncontrollable but observable modes.
    largest_fixed, smallest_free : float
        The largest PBH singular value classified fixed (0 if none) and the smallest classified
        not fixed (``inf`` if none), in the balanced normalised data, against the threshold.
    cosines : tuple of float
        The cosines between each cluster's left-uncontrollable and right-unobservable
        subspaces (those above ``_BOTH_COSINE`` count modes that are both).
    """

    modes: np.ndarray
    unobservable: np.ndarray
    uncontrollable: np.ndarray
    largest_fixed: float
    smallest_free: float
    cosines: tuple = ()


def _orth_real(X: np.ndarray) -> np.ndarray:
    """Real orthonormal basis of the span of ``X``'s columns (real and imaginary parts)."""
    if not X.size:
        return np.zeros((X.shape[0], 0))
    R = np.column_stack([X.real, X.imag]) if np.iscomplexobj(X) else X
    U, sv, _ = np.linalg.svd(R, full_matrices=False)
    return U[:, : int(np.sum(sv > 1e-8 * max(sv[0], 1e-300)))]


def fixed_mode_structure(A, B, C, tol: float | None = None) -> FixedModeStructure:
    """The fixed modes of ``(A, B, C)`` by the PBH rank test, cluster by cluster (Kalman).

    For each cluster of eigenvalues (overlapping error discs, :data:`FIXED_MODE_CLUSTER`;
    tested at its mean) the unobservable and the left-uncontrollable generalised eigenspaces
    are found by SVD rank decisions against ``tol`` (:data:`FIXED_MODE_TOL`, with its reasons)
    on the balanced, normalised data; the cluster's fixed count is their dimensions' sum less
    the modes that are both (the rank of the cosines between the two). One pass over the given matrices: no
    eigenvector enters a decision, and nothing already removed perturbs the next test.
    """
    tol = FIXED_MODE_TOL if tol is None else float(tol)
    A, B, C = (np.asarray(m, dtype=float) for m in (A, B, C))
    n = A.shape[0]
    if not n:
        z = np.zeros((0, 0))
        return FixedModeStructure(np.zeros(0, dtype=complex), z, z, 0.0, float("inf"))
    d = _balance(A, B, C)
    Ab, Bb, Cb = A * d[None, :] / d[:, None], B / d[:, None], C * d[None, :]
    nA = np.linalg.norm(Ab) or 1.0
    nb, nc = np.linalg.norm(Bb), np.linalg.norm(Cb)
    a = Ab / nA
    b = Bb / nb if nb else Bb
    c = Cb / nc if nc else Cb
    lam, radius = _eigen_radii(a)
    modes, Ns, Ls, nboth, seen, cosines = [], [], [], 0, [], []
    for idx in _clusters(lam, radius):
        mean = complex(np.mean(lam[idx]))
        real = abs(mean.imag) <= np.max(radius[idx])
        if not real and mean.imag < 0:
            continue  # its conjugate cluster stands for it
        at = mean.real if real else mean
        N = _null_chain(a, c, at, len(idx), tol, seen)  # right, unobservable (balanced)
        W = _null_chain(a.T, b.T, at, len(idx), tol, seen)  # left, uncontrollable (balanced)
        both = 0
        if N.shape[1] and W.shape[1]:
            cos = np.linalg.svd(_unit_columns(W).conj().T @ _unit_columns(N), compute_uv=False)
            both = int(np.sum(cos > _BOTH_COSINE))
            cosines += [float(x) for x in cos]
        k = N.shape[1] + W.shape[1] - both
        modes += [mean * nA] * k + ([np.conj(mean) * nA] * k if not real else [])
        if N.shape[1]:
            Ns.append(d[:, None] * N)  # back to the given coordinates: x = D x_b
        if W.shape[1]:
            Ls.append((W / d[:, None], both))  # left vectors: w = D^-1 w_b
        nboth += both
    No = _orth_real(np.column_stack(Ns)) if Ns else np.zeros((n, 0))
    Wo = np.zeros((n, 0))
    if Ls:
        Lo = _orth_real(np.column_stack([w for w, _ in Ls]))
        # the left-uncontrollable vectors orthogonal to the unobservable subspace: the null
        # space of No^T Lo, of the dimension the cosines above gave (conjugates counted twice)
        want = Lo.shape[1] - _real_dim(Ls)
        if No.shape[1] and want < Lo.shape[1]:
            _, _, Vh = np.linalg.svd(No.T @ Lo)
            Wo = Lo @ Vh[Lo.shape[1] - want :].T if want > 0 else np.zeros((n, 0))
        else:
            Wo = Lo
    fixed_vals = [f for f, _ in seen if f > 0]
    free_vals = [g for _, g in seen]
    return FixedModeStructure(
        np.asarray(modes, dtype=complex),
        No,
        Wo,
        float(max(fixed_vals, default=0.0)),
        float(min(free_vals, default=float("inf"))),
        tuple(cosines),
    )


def _unit_columns(X: np.ndarray) -> np.ndarray:
    return X / np.linalg.norm(X, axis=0, keepdims=True)


def _real_dim(Ls) -> int:
    """The real dimension of the 'both' parts: a complex cluster's count stands for two."""
    return sum(both * (2 if np.iscomplexobj(w) else 1) for w, both in Ls)


def fixed_modes(L, tol: float | None = None) -> np.ndarray:
    """Eigenvalues of ``L`` that no output feedback moves: unobservable or uncontrollable (PBH).

    A mode ``lam`` with ``[A - lam I; C]`` or ``[A - lam I, B]`` rank deficient stays an
    eigenvalue of ``A - K B C`` for every ``K``. The door angle in a velocity loop is one (a
    pure integrator at z = 1); delay chains that the cut never sees are others (Jordan blocks
    at z = 0). :func:`fixed_mode_structure` finds them, against :data:`FIXED_MODE_TOL`.
    """
    A, B, C, _ = _abcd(L)
    if not A.size:
        return np.zeros(0, dtype=complex)
    return fixed_mode_structure(A, B, C, tol).modes


def _complement(v: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the complement of unit ``v``: a Householder reflector's columns.

    Continuous in ``v`` (unlike an SVD of the projector, whose basis of a repeated singular value
    may rotate under rounding), so equal inputs to rounding give equal reduced models; for a
    coordinate vector ``e_k`` it deletes the coordinate exactly.
    """
    k = int(np.argmax(np.abs(v)))
    w = v.copy()
    w[k] += np.sign(v[k]) if v[k] != 0 else 1.0
    H = np.eye(len(v)) - 2.0 * np.outer(w, w) / (w @ w)  # H e_k = -sign(v_k) v
    return np.delete(H, k, axis=1)


def _snap(v: np.ndarray) -> np.ndarray:
    """``v`` as the coordinate vector it is to rounding (entries <= 1e-13 |v| elsewhere), so that
    removing it deletes that state exactly and the other states keep their values."""
    k = int(np.argmax(np.abs(v)))
    rest = np.delete(np.abs(v), k)
    if rest.size == 0 or np.max(rest) <= 1e-13 * abs(v[k]):
        e = np.zeros_like(v)
        e[k] = 1.0
        return e
    return v / np.linalg.norm(v)


def _project_out(A, B, C, Q_all, X):
    """Restrict to the orthogonal complement of the columns of ``X`` (given coordinates), one
    Householder complement per basis vector, each vector first snapped to a coordinate."""
    cur = [X[:, i] for i in range(X.shape[1])]
    while cur:
        v = _snap(cur.pop(0))
        Q = _complement(v)
        A, B, C = Q.T @ A @ Q, Q.T @ B, C @ Q
        Q_all = Q_all @ Q
        rest = []
        for x in cur:  # re-expressed in the new coordinates, orthogonalised against what went
            y = Q.T @ x
            if np.linalg.norm(y) > 1e-8 * np.linalg.norm(x):
                rest.append(y)
        if rest:
            rest = list(_orth_real(np.column_stack(rest)).T)
        cur = rest
    return A, B, C, Q_all


def project_fixed_modes(A, B, C, tol: float | None = None):
    """``(A, B, C, Q)`` with the fixed modes projected out; ``Q`` the basis (``Q^T x`` the state).

    The unobservable subspace (:func:`fixed_mode_structure`) is A-invariant and in ker C:
    restricting to its orthogonal complement keeps every output. Then the uncontrollable but
    observable part: its left vectors ``w`` (``w^T B = 0``, orthogonal to the first subspace)
    span an A^T-invariant subspace whose complement holds ``B``: restricting to it keeps every
    response from rest. Real and complex fixed modes alike (a complex pair as the real span of
    its vectors). Each basis vector is removed with a Householder complement, snapped to the
    coordinate vector it is to rounding first, so a state that is a fixed mode by itself is
    deleted exactly and the others keep their coordinates (and names, in
    :func:`powerassist.analysis.loops.remove_fixed_modes_named`).
    """
    A, B, C = (np.asarray(m, dtype=float) for m in (A, B, C))
    Q_all = np.eye(A.shape[0])
    if not A.shape[0]:
        return A, B, C, Q_all
    fs = fixed_mode_structure(A, B, C, tol)
    A, B, C, Q_all = _project_out(A, B, C, Q_all, fs.unobservable)
    if fs.uncontrollable.shape[1]:
        A, B, C, Q_all = _project_out(A, B, C, Q_all, Q_all.T @ fs.uncontrollable)
        # (the vectors lie in the kept complement; Q_all^T maps them to the current state)
    return A, B, C, Q_all


def remove_fixed_modes(L, tol: float | None = None):
    """``L`` with its :func:`fixed_modes` projected out (same input-output map).

    See :func:`project_fixed_modes` for the projection.
    """
    sys = control.ss(L)
    A, B, C, _ = project_fixed_modes(sys.A, sys.B, sys.C, tol)
    D = np.asarray(sys.D, dtype=float)
    return control.ss(A, B, C, D, sys.dt, inputs=sys.input_labels, outputs=sys.output_labels)


def _is_discrete(L) -> bool:
    return bool(control.isdtime(L, strict=True))


def loop_spectral_radius(L, K: float, fixed: np.ndarray | None = None) -> float:
    """Spectral radius of the loop closed with gain ``K``, without the :func:`fixed_modes`."""
    lam = _closed_loop_eigenvalues(L, K, fixed)
    return float(np.max(np.abs(lam))) if len(lam) else 0.0


def _closed_loop_eigenvalues(L, K: float, fixed=None) -> np.ndarray:
    lam = list(np.linalg.eigvals(closed_loop_matrix(L, K)))
    for f in fixed_modes(L) if fixed is None else fixed:
        if lam:
            lam.pop(int(np.argmin(np.abs(np.asarray(lam) - f))))
    return np.asarray(lam, dtype=complex)


def loop_growth(L, K: float, fixed: np.ndarray | None = None) -> float:
    """How unstable the loop closed with ``K`` is: ``max |z| - 1`` (discrete) or ``max Re s``.

    Negative: stable. The :func:`fixed_modes` are left out.
    """
    lam = _closed_loop_eigenvalues(L, K, fixed)
    if not len(lam):
        return -1.0
    return float(np.max(np.abs(lam)) - 1.0) if _is_discrete(L) else float(np.max(lam.real))


def is_stable(L, fixed: np.ndarray | None = None) -> bool:
    """``L`` itself stable (its eigenvalues without the :func:`fixed_modes`)."""
    return loop_growth(L, 0.0, fixed) < 0


def closed_loop_matrix(L, K: float) -> np.ndarray:
    """State matrix of ``x+ = A x + B u, y = C x + D u`` with ``u = -K y``."""
    A, B, C, D = _abcd(L)
    M = np.eye(D.shape[0]) + K * D
    return A - K * B @ np.linalg.solve(M, C)


def _growth_of(L, fixed: np.ndarray):
    """``ks -> loop_growth(L, k, fixed)`` for an array of gains, in batched numpy calls.

    The closed-loop matrices of all the gains are stacked and go through one
    ``numpy.linalg.solve`` and one ``numpy.linalg.eigvals`` (which run the same LAPACK routine
    on each matrix as the one-gain calls: the same numbers, bit for bit); the fixed modes are
    taken out of each spectrum as :func:`_closed_loop_eigenvalues` does (the nearest remaining
    eigenvalue, first in order on a tie).
    """
    A, B, C, D = _abcd(L)
    discrete = _is_discrete(L)
    fixed = np.asarray(fixed, dtype=complex)

    def growth(ks) -> np.ndarray:
        ks = np.asarray(ks, dtype=float)
        if not A.size:
            return np.full(ks.shape, -1.0)
        K = ks[:, None, None]
        M = np.eye(D.shape[0]) + K * D
        X = np.linalg.solve(M, np.broadcast_to(C, (len(ks), *C.shape)))
        lam = np.linalg.eigvals(A - (K * B) @ X)
        keep = np.ones(lam.shape, dtype=bool)
        rows = np.arange(len(ks))
        for f in fixed:
            left = keep.any(axis=1)
            dist = np.where(keep, np.abs(lam - f), np.inf)
            j = np.argmin(dist, axis=1)
            keep[rows[left], j[left]] = False
        val = np.abs(lam) if discrete else lam.real
        out = np.max(np.where(keep, val, -np.inf), axis=1)
        if discrete:
            out = out - 1.0
        return np.where(keep.any(axis=1), out, -1.0)

    return growth


#: Gains of the K_max scan evaluated per batched call (the scan stops at the first unstable one).
SCAN_BATCH = 64


@small_linalg()
def stable_gain_limit(
    L, k_hi: float = 1e6, n_scan: int = 400, rtol: float = 1e-6
) -> tuple[float, bool]:
    """``(K_max, open_loop_stable)`` for ``u = -K y`` around ``L`` (SISO, any ``dt``).

    ``K_max`` is the first gain above 0 where a closed-loop eigenvalue reaches the unit circle
    (discrete) or the imaginary axis (continuous): 0 if the loop is already unstable at K = 0,
    ``inf`` if none up to ``k_hi``. Found by a log-spaced scan and refined by bisection. A
    marginally stable ``L`` (an integrator) that every small gain stabilises gets its ``K_max``
    with ``open_loop_stable`` False.
    :func:`fixed_modes` are left out: no gain moves them (check them separately).

    The scan evaluates :data:`SCAN_BATCH` gains per batched eigenvalue call (the same
    eigenvalues as one call per gain, bit for bit; issue #22: 10,332 separate calls in
    ``analyze fspac``), the bisection one gain a step.
    """
    sys = control.ss(L)
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ValueError(
            f"stable_gain_limit: L must be SISO; got {sys.noutputs} x {sys.ninputs} (use disk_margins)"
        )
    growth = _growth_of(L, fixed_modes(L))

    def unstable(k):
        return bool(growth(np.asarray([k]))[0] >= 0.0)

    ks = np.concatenate([[0.0], np.logspace(-4, np.log10(k_hi), n_scan)])
    g0 = float(growth(ks[:1])[0])
    open_loop_stable = not g0 >= 0.0
    if not open_loop_stable:
        # a marginal L (an integrator: growth exactly 0) may still be stabilised by any small
        # gain; a strictly unstable one has no K_max (not every gain in [0, K) is stable)
        if g0 > 1e-9 or unstable(ks[1]):
            return 0.0, False
    for start in range(1, len(ks), SCAN_BATCH):
        bad = growth(ks[start : start + SCAN_BATCH]) >= 0.0
        if bad.any():
            i = start + int(np.argmax(bad))
            lo, hi = ks[i - 1], ks[i]  # ks[0] = 0: the gain before the first is 0
            while hi - lo > rtol * hi:
                mid = 0.5 * (lo + hi)
                if unstable(mid):
                    hi = mid
                else:
                    lo = mid
            return 0.5 * (lo + hi), open_loop_stable
    return float("inf"), open_loop_stable


def unit_circle_frequencies(dt: float, n: int = 4000) -> np.ndarray:
    """Frequencies (rad/s) from 1e-3 rad/s to the Nyquist frequency, log-spaced plus the end."""
    w_ny = np.pi / dt
    # logspace's last point can exceed w_ny by an ulp (dt = 0.1), which python-control warns on
    grid = np.minimum(np.logspace(-3, np.log10(w_ny), n), w_ny)
    return np.unique(np.concatenate([grid, [w_ny]]))


def loop_frequencies(L, n: int = 4000) -> np.ndarray:
    """A dense grid for ``L`` (rad/s): :func:`unit_circle_frequencies` if discrete, else from
    1e-3 x the slowest to 1e3 x the fastest eigenvalue magnitude."""
    if _is_discrete(L):
        return unit_circle_frequencies(control.ss(L).dt, n)
    lam = np.abs(np.linalg.eigvals(np.asarray(control.ss(L).A))) if control.ss(L).nstates else []
    lam = [x for x in lam if x > 1e-9] or [1.0]
    return np.logspace(np.log10(min(lam)) - 3, np.log10(max(lam)) + 3, n)


@small_linalg()
def frequency_response(L, omega: np.ndarray) -> np.ndarray:
    """Complex ``L(e^{j omega dt})`` (discrete) or ``L(j omega)`` (continuous), SISO.

    ``C (zI - A)^-1 B + D`` by one batched solve over all frequencies (python-control's
    ``frequency_response`` evaluates them one by one: 33 responses of the FSPAC loop at 4000
    frequencies took 5.7 s that way and 0.5 s batched, profiled on this machine); the same
    numbers, checked against it in the tests.
    """
    omega = np.asarray(omega, dtype=float)
    if not isinstance(L, control.StateSpace):
        resp = control.frequency_response(L, omega)
        return np.asarray(resp.complex).reshape(-1)
    A, B, C, D = _abcd(L)
    if B.shape[1] != 1 or C.shape[0] != 1:
        raise ValueError(f"frequency_response: L must be SISO; got {C.shape[0]} x {B.shape[1]}")
    z = np.exp(1j * omega * L.dt) if _is_discrete(L) else 1j * omega
    if not A.size:
        return np.full(len(z), complex(D[0, 0]))
    M = z[:, None, None] * np.eye(A.shape[0]) - A
    X = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (len(z), *B.shape)))
    return (C @ X)[:, 0, 0] + D[0, 0]


def margins_from_response(H: np.ndarray, omega: np.ndarray) -> tuple[float, float, float, float]:
    """Gain margin (factor), phase margin (deg) and their crossover frequencies from ``H(omega)``.

    Computed with python-control's ``stability_margins`` on the frequency-response data (an
    FRD), which avoids converting a high-order discrete model to a transfer function. ``inf``
    where there is no crossover.
    """
    gm, pm, _, wpc, wgc, _ = control.stability_margins(control.frd(H, omega), returnall=False)
    return float(gm), float(pm), float(wpc), float(wgc)


@dataclass(frozen=True)
class DiskMargins:
    """python-control's disk margins of ``L`` (balanced, ``skew = 0``, unless stated).

    ``disk_margin`` is the radius ``alpha`` of the disk; the gain may vary by any factor in
    ``[1/gain_margin, gain_margin]`` together with any phase within ``phase_margin_deg`` (in
    every loop of a MIMO ``L`` at once); ``gain_margin_dB`` is ``gain_margin`` in dB (what
    ``control.disk_margins`` returns); ``frequency`` (rad/s) where the margin is smallest.
    """

    disk_margin: float
    gain_margin: float
    gain_margin_dB: float
    phase_margin_deg: float
    frequency: float
    skew: float


def disk_margins(L, omega: np.ndarray | None = None, skew: float = 0.0) -> DiskMargins:
    """Disk margins of ``L`` (SISO or MIMO) with ``control.disk_margins`` on a dense grid."""
    w = loop_frequencies(L, 2000) if omega is None else np.asarray(omega)
    dm, dgm, dpm = control.disk_margins(L, w, skew=skew, returnall=True)
    k = int(np.argmin(dm))
    gm_db = float(dgm[k])
    return DiskMargins(
        float(dm[k]), float(10 ** (gm_db / 20)), gm_db, float(dpm[k]), float(w[k]), float(skew)
    )


@dataclass(frozen=True)
class CircleCriterionResult:
    """The circle criterion for a sector ``[k1, k2]`` (``k1 = 0`` unless given).

    Attributes
    ----------
    sector : tuple of float
        The sector tested, ``(k1, k2)``.
    linear_part_stable : bool
        The loop closed with ``k1`` stable (for ``k1 = 0``: ``L`` itself).
    min_real_part : float
        ``min over omega of Re L``, on the unit circle or the imaginary axis.
    max_sector : float
        For ``k1 = 0``, the largest ``k2`` the criterion certifies: ``-1 / min_real_part``
        (``inf`` if it is >= 0). For ``k1 > 0``, the largest ``k2`` with the same ``k1``.
    holds : bool
        Absolute stability for any time-varying gain in the sector.
    """

    sector: tuple[float, float]
    linear_part_stable: bool
    min_real_part: float
    max_sector: float
    holds: bool


def circle_criterion(
    L, k: float, omega: np.ndarray | None = None, k_min: float = 0.0
) -> CircleCriterionResult:
    """Circle criterion for ``u = -phi(t, y)``, ``k_min y^2 <= phi(t, y) y <= k y^2``, around ``L``.

    For a sector ``[0, k]`` the circle is the half-plane ``Re > -1/k``: the loop is absolutely
    stable (uniformly, exponentially, whatever the time variation of the gain) if ``L`` is stable
    and ``Re L > -1/k`` on the whole unit circle (discrete) or imaginary axis (continuous). For
    ``0 < k_min < k``: the loop closed with ``k_min`` is stable and
    ``Re[(1 + k L) / (1 + k_min L)] > 0`` (Khalil Thm. 7.1: ``Z = (1 + k L)(1 + k_min L)^-1``
    strictly positive real). Evaluated on a dense grid (:func:`loop_frequencies`).

    Assumptions (state them with any verdict): ``L`` is the linearisation of everything in the
    loop except the gain; other non-linearities (Coulomb friction, quantisation, the drive's
    force limit) are outside it.
    """
    if not k > k_min >= 0:
        raise ValueError(
            f"circle_criterion: sector bound k must be > 0 and k_min in [0, k); got [{k_min}, {k}]"
        )
    w = loop_frequencies(L) if omega is None else np.asarray(omega)
    H = frequency_response(L, w)
    mn = float(np.min(H.real))
    if k_min == 0:
        stable = is_stable(L)
        max_k = float("inf") if mn >= 0 else -1.0 / mn
        return CircleCriterionResult(
            (0.0, float(k)), bool(stable), mn, max_k, bool(stable and k < max_k)
        )
    stable = loop_growth(L, k_min) < 0

    # Re[(1 + k H)/(1 + k1 H)] > 0 for k < max_k: bisection on k (monotone: the disk shrinks)
    def ok(kk):
        return bool(np.min(((1 + kk * H) / (1 + k_min * H)).real) > 0)

    lo, hi = k_min, max(k, 2 * k_min)
    if not ok(k_min * (1 + 1e-9)):
        max_k = k_min
    else:
        while ok(hi) and hi < 1e12:
            lo, hi = hi, 2 * hi
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if ok(mid) else (lo, mid)
        max_k = float("inf") if hi >= 1e12 else lo
    return CircleCriterionResult(
        (float(k_min), float(k)), bool(stable), mn, max_k, bool(stable and ok(k))
    )


def describing_function_check(
    L, nonlinearity, amplitudes: np.ndarray, omega: np.ndarray | None = None
):
    """Limit-cycle candidates ``L(j w) N(a) = -1`` with python-control's describing functions.

    Returns
    -------
    intersections : list of (amplitude, frequency rad/s)
        Empty when no limit cycle is predicted.
    Nvals : numpy.ndarray
        ``N(a)`` at ``amplitudes``.
    """
    w = loop_frequencies(L, 2000) if omega is None else omega
    resp = control.describing_function_response(L, nonlinearity, amplitudes, omega=w, refine=True)
    inter = (
        [] if resp.intersections is None else [(float(a), float(f)) for a, f in resp.intersections]
    )
    return inter, np.asarray(resp.N_vals)
