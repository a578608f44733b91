"""Frequency-domain stability tools for a loop broken at a scalar gain.

The loop is ``u = -K y`` around a discrete-time linear system ``L`` (``y = L u``), python-control
state space with ``dt > 0``. Tools:

- :func:`stable_gain_limit`: the largest ``K_max`` such that the loop is stable for every
  constant gain in ``[0, K_max)``, from the closed-loop eigenvalues (exact, also when ``L`` is
  itself unstable, where a Bode gain margin is meaningless);
- :func:`circle_criterion`: absolute stability for *any* time-varying gain ``K(t)`` in a sector
  ``[0, k]``; python-control has none, so it is implemented on the frequency response;
- :func:`describing_function_check`: limit-cycle candidates of a static nonlinearity in the loop,
  with python-control's describing-function tools.

References
----------
H. K. Khalil, *Nonlinear Systems*, 3rd ed., Thm. 7.1 (circle criterion) and Sec. 7.2
(describing functions); the discrete-time circle criterion is the same condition on the unit
circle (Haddad & Bernstein, 1994).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np


def _abcd(L):
    sys = control.ss(L)
    return np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C), np.asarray(sys.D)


def spectral_radius(A: np.ndarray) -> float:
    """Largest eigenvalue magnitude (discrete-time stability iff < 1)."""
    return float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0


def fixed_modes(L, tol: float = 1e-9) -> np.ndarray:
    """Eigenvalues of ``L`` that no output feedback moves: unobservable or uncontrollable (PBH).

    A mode with right eigenvector ``v`` and ``C v = 0``, or left eigenvector ``w`` and
    ``w^H B = 0``, stays an eigenvalue of ``A - K B C`` for every ``K``. The door angle in a
    velocity loop is one (a pure integrator at z = 1).
    """
    A, B, C, _ = _abcd(L)
    if not A.size:
        return np.zeros(0, dtype=complex)
    lam, V = np.linalg.eig(A)
    lamw, W = np.linalg.eig(A.T.conj())
    fixed = []
    for i, li in enumerate(lam):
        v = V[:, i] / np.linalg.norm(V[:, i])
        j = int(np.argmin(np.abs(lamw.conj() - li)))
        w = W[:, j] / np.linalg.norm(W[:, j])
        if np.linalg.norm(C @ v) <= tol * max(np.linalg.norm(C), 1.0) or np.linalg.norm(
            w.conj() @ B
        ) <= tol * max(np.linalg.norm(B), 1.0):
            fixed.append(li)
    return np.asarray(fixed, dtype=complex)


def remove_fixed_modes(L, tol: float = 1e-9):
    """``L`` with its real :func:`fixed_modes` projected out (same input-output map).

    An unobservable mode with eigenvector ``v`` spans an A-invariant subspace; restricting to
    its orthogonal complement keeps every output. An uncontrollable mode with left eigenvector
    ``w`` leaves ``w^perp`` invariant and holds ``B``; restricting to it keeps every response
    from rest. Done one real mode at a time (complex fixed modes are kept).
    """
    sys = control.ss(L)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    changed = True
    while changed and A.shape[0]:
        changed = False
        lam, V = np.linalg.eig(A)
        lamw, W = np.linalg.eig(A.T)
        for i, li in enumerate(lam):
            if abs(li.imag) > 1e-12:
                continue
            v = np.real(V[:, i])
            v /= np.linalg.norm(v)
            j = int(np.argmin(np.abs(lamw - li)))
            w = np.real(W[:, j])
            w /= np.linalg.norm(w)
            basis = None
            if np.linalg.norm(C @ v) <= tol * max(np.linalg.norm(C), 1.0):
                basis = v
            elif np.linalg.norm(w @ B) <= tol * max(np.linalg.norm(B), 1.0):
                basis = w
            if basis is None:
                continue
            # orthonormal complement of `basis`
            Q = np.linalg.svd(np.eye(A.shape[0]) - np.outer(basis, basis))[0][:, : A.shape[0] - 1]
            A, B, C = Q.T @ A @ Q, Q.T @ B, C @ Q
            changed = True
            break
    return control.ss(A, B, C, D, sys.dt)


def loop_spectral_radius(L, K: float, fixed: np.ndarray | None = None) -> float:
    """Spectral radius of the loop closed with gain ``K``, without the :func:`fixed_modes`."""
    lam = list(np.linalg.eigvals(closed_loop_matrix(L, K)))
    for f in fixed_modes(L) if fixed is None else fixed:
        if lam:
            lam.pop(int(np.argmin(np.abs(np.asarray(lam) - f))))
    return float(np.max(np.abs(lam))) if lam else 0.0


def closed_loop_matrix(L, K: float) -> np.ndarray:
    """State matrix of ``x+ = A x + B u, y = C x + D u`` with ``u = -K y``."""
    A, B, C, D = _abcd(L)
    M = np.eye(D.shape[0]) + K * D
    return A - K * B @ np.linalg.solve(M, C)


def stable_gain_limit(
    L, k_hi: float = 1e6, n_scan: int = 400, rtol: float = 1e-6
) -> tuple[float, bool]:
    """``(K_max, open_loop_stable)`` for ``u = -K y`` around discrete-time ``L``.

    ``K_max`` is the first gain above 0 where a closed-loop eigenvalue reaches the unit circle
    (0 if the loop is already unstable at K = 0, ``inf`` if none up to ``k_hi``). Found by a
    log-spaced scan and refined by bisection. :func:`fixed_modes` are left out: no gain moves
    them (check them separately).
    """
    if not control.isdtime(L, strict=True):
        raise ValueError("stable_gain_limit: L must be a discrete-time system (dt > 0)")
    fixed = fixed_modes(L)
    if loop_spectral_radius(L, 0.0, fixed) >= 1.0:
        return 0.0, False
    ks = np.concatenate([[0.0], np.logspace(-4, np.log10(k_hi), n_scan)])
    prev = 0.0
    for k in ks[1:]:
        if loop_spectral_radius(L, k, fixed) >= 1.0:
            lo, hi = prev, k
            while hi - lo > rtol * hi:
                mid = 0.5 * (lo + hi)
                if loop_spectral_radius(L, mid, fixed) >= 1.0:
                    hi = mid
                else:
                    lo = mid
            return 0.5 * (lo + hi), True
        prev = k
    return float("inf"), True


def unit_circle_frequencies(dt: float, n: int = 4000) -> np.ndarray:
    """Frequencies (rad/s) from 1e-3 rad/s to the Nyquist frequency, log-spaced plus the end."""
    w_ny = np.pi / dt
    return np.unique(np.concatenate([np.logspace(-3, np.log10(w_ny), n), [w_ny]]))


def frequency_response(L, omega: np.ndarray) -> np.ndarray:
    """Complex ``L(e^{j omega dt})`` (discrete) or ``L(j omega)`` (continuous), SISO."""
    resp = control.frequency_response(L, omega)
    return np.asarray(resp.complex).reshape(-1)


def margins_from_response(H: np.ndarray, omega: np.ndarray) -> tuple[float, float, float, float]:
    """Gain margin (factor), phase margin (deg) and their crossover frequencies from ``H(omega)``.

    Computed with python-control's ``stability_margins`` on the frequency-response data (an
    FRD), which avoids converting a high-order discrete model to a transfer function. ``inf``
    where there is no crossover.
    """
    gm, pm, _, wpc, wgc, _ = control.stability_margins(control.frd(H, omega), returnall=False)
    return float(gm), float(pm), float(wpc), float(wgc)


@dataclass(frozen=True)
class CircleCriterionResult:
    """The circle criterion for a sector ``[0, k]``.

    Attributes
    ----------
    sector : tuple of float
        The sector tested, ``(0, k)``.
    linear_part_stable : bool
        ``L`` itself stable (required for a sector starting at 0).
    min_real_part : float
        ``min over omega of Re L(e^{j omega dt})``.
    max_sector : float
        The largest ``k`` the criterion certifies: ``-1 / min_real_part`` (``inf`` if it is >= 0).
    holds : bool
        ``linear_part_stable and k < max_sector``: absolute stability for any time-varying gain in
        the sector.
    """

    sector: tuple[float, float]
    linear_part_stable: bool
    min_real_part: float
    max_sector: float
    holds: bool


def circle_criterion(L, k: float, omega: np.ndarray | None = None) -> CircleCriterionResult:
    """Circle criterion for ``u = -phi(t, y)``, ``0 <= phi(t, y) y <= k y^2``, around ``L``.

    For a sector ``[0, k]`` the circle is the half-plane ``Re > -1/k``: the loop is absolutely
    stable (uniformly, exponentially, whatever the time variation of the gain) if ``L`` is stable
    and ``Re L(e^{j omega dt}) > -1/k`` on the whole unit circle. Evaluated on a dense
    log-spaced grid from 1e-3 rad/s to the Nyquist frequency.

    Assumptions (state them with any verdict): ``L`` is the linearisation of everything in the
    loop except the gain; other non-linearities (Coulomb friction, quantisation, the drive's
    force limit) are outside it.
    """
    if k <= 0:
        raise ValueError(f"circle_criterion: sector bound k must be > 0; got {k}")
    dt = control.ss(L).dt
    w = unit_circle_frequencies(dt) if omega is None else np.asarray(omega)
    re = frequency_response(L, w).real
    stable = loop_spectral_radius(L, 0.0) < 1.0
    mn = float(np.min(re))
    max_k = float("inf") if mn >= 0 else -1.0 / mn
    return CircleCriterionResult(
        (0.0, float(k)), bool(stable), mn, max_k, bool(stable and k < max_k)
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
    dt = control.ss(L).dt
    w = unit_circle_frequencies(dt, 2000) if omega is None else omega
    resp = control.describing_function_response(L, nonlinearity, amplitudes, omega=w, refine=True)
    inter = (
        [] if resp.intersections is None else [(float(a), float(f)) for a, f in resp.intersections]
    )
    return inter, np.asarray(resp.N_vals)
