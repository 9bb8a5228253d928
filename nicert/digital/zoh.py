"""The ZOH-NI check of a sampled plant: the linear test, recomputed with plain numpy/scipy.

A plant ``x' = A x + B u``, ``y = C x`` (``D = 0``) driven through a zero-order hold of
period ``T`` and sampled gives ``x_{k+1} = A_d x_k + B_d u_k``, ``y_k = C x_k`` with
``A_d = e^{A T}`` and ``B_d = int_0^T e^{A s} ds B``. It is *ZOH-NI* with storage
``V = x^T P x / 2`` if ``V(x_{k+1}) - V(x_k) <= u_k^T (y_{k+1} - y_k)`` for all ``(x_k, u_k)``
(Shi, Petersen, Vladimirov, MTNS 2024), i.e. if the symmetric matrix

``M = [[A_d^T P A_d - P, A_d^T P B_d - (A_d - I)^T C^T],
       [B_d^T P A_d - C (A_d - I), B_d^T P B_d - C B_d - B_d^T C^T]]``

is negative semidefinite (``[derived]`` in the project's theory note: it is twice the
dissipation form). This module is the trusted checker of that claim: :func:`check_zoh`
recomputes ``A_d``, ``B_d`` and ``M`` from the continuous plant, ``T`` and ``P`` alone. It
imports no solver and no search code.

Why ``M`` is only semidefinite [derived]
----------------------------------------
For an equilibrium ``A x + B u = 0`` the state, ``V`` and ``y`` do not move, so
``k^T M k = 0`` for every ``k = (-A^{-1} B v, v)``: ``M`` has (at least) an ``m``-dimensional
null space and ``lambda_max(M) = 0`` in exact arithmetic. ``M <= 0`` therefore *requires*
``M k = 0``; a short computation gives ``M k = [(A_d - I)^T r; B_d^T r]`` with
``r = -(P A^{-1} B + C^T) v``, so the checker tests the equality ``P A^{-1} B + C^T = 0``
("lossless equilibria", the NI-lemma equality ``B + A Y C^T = 0`` with ``Y = P^{-1}``) to
relative tolerance, and judges ``lambda_max(M)`` against a bound on its rounding error.

Rounding bound
--------------
Everything is evaluated in the coordinates ``x = S xn``, ``u = R un`` with ``S``, ``R``
diagonal powers of two (exact scaling): ``S`` brings the diagonal of ``Pn = S P S`` into
``[1/2, 2)`` and ``R`` brings the input diagonal of ``N`` (below) to the same range, so badly
scaled plants are judged fairly. With ``Ab = [A_dn, B_dn]`` (shape ``n x (n + m)``) and

``N = |Ab|^T |Pn| |Ab| + [[|Pn|, |A_dn - I|^T |Cn|^T], [|Cn| |A_dn - I|, 2 |Cn| |B_dn|]]``

(entrywise absolute values, the scale of ``Mn``'s terms), the check accepts

``lambda_max(Mn) <= nsd * 8 (n + m) eps ||N||_2``

(``eps`` the machine epsilon, ``nsd`` the tolerance factor, default 1) for the *exact* data:
for ``n + m <= ZOH_BALL_MAX`` the left side is an upper bound from ball arithmetic, with
``[[A_dn, B_dn], [0, I]] = expm([[An, Bn], [0, 0]] T)`` enclosed by Arb's rigorous matrix
exponential (:func:`_m_max_upper`). The margin is what a floating-point ``P`` can reach: its
rounding ``|dP| <= u |P|`` moves ``Mn`` by at most ``u ||N||``. Nothing in it grows with
``||A T||``: the earlier float bound ``8 (n + m) eps (1 + ||An T||_1) ||N||`` (the
documented accuracy of :func:`scipy.linalg.expm`, not a proved bound) was inflated 5e7-fold
by a 1e8 rad/s lag at ``T = 0.5`` whose sampled dynamics are exactly zero, and accepted a
``P`` with ``lambda_max(Mn) / ||N|| = 5e-8``. Above ``ZOH_BALL_MAX`` the float ``Mn`` is
judged with that bound only where ``||An T||_1 <= 1`` (so the factor is at most 2);
otherwise the check fails and says why.

Storage coordinates
-------------------
``N`` is built from entrywise absolute values, so non-normal state coordinates inflate it:
``T = I + 1e3 e_i e_j^T - 10^1.5 e_j e_k^T`` made a storage refused in modal coordinates
(``lambda_max(Mn) / ||N|| = 1.7e-5``) pass. For ``n + m <= ZOH_BALL_MAX`` the check therefore
also requires ``lambda_max(M') <= nsd * 8 (n + m) eps ||N'||_2`` for ``M' = W^T Mn W``,
``W = blkdiag(Tt, I_m)``, ``Tt = L^-T`` with ``L`` a float Cholesky factor of ``Pn``
(:func:`_storage_coordinates`): ``Tt`` is exact data, exactly upper triangular with a
non-zero diagonal, hence nonsingular, so ``M'`` has the inertia of ``M`` (Sylvester's law)
and ``M' <= 0`` iff ``M <= 0``; ``M'`` is formed in ball arithmetic from the enclosure of
``Mn``. ``N'`` is built as ``N`` from the moved data ``Tt^-1 [A_dn, B_dn] W``, ``Tt^T Pn Tt``
(close to ``I``), ``Cn Tt``: coordinates fixed by ``P`` up to an orthogonal change, not by how
the file writes the state. Both tests must pass (the second can only reject more). Above
``ZOH_BALL_MAX`` only the first applies.

The equality ``P A^{-1} B + C^T = 0`` is judged as a whole and mode by mode (the right
eigenvectors ``v_k`` of each decoupled block of ``An``: ``||v_k^T R|| <= equality ||Cn v_k||
+ level``), with the residual enclosed by a ball solve, so a fast lag's large ``||Cn||``
cannot dilute a slow mode's tolerance either. Nothing is divided by a tolerance.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

import flint
import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from nicert.errors import NonFiniteError, ParameterError
from nicert.models.plant import Plant
from nicert.ni.certificate import Check, VerificationReport
from nicert.ni.check import modal_rows, relative_residual, within
from nicert.ni.enclosures import (
    PREC,
    arb,
    ball_to_numpy,
    components,
    fro_upper,
    gamma,
    is_spd,
    precision,
)

__all__ = [
    "ZohCheck",
    "ZohTolerances",
    "check_sample_time",
    "check_zoh",
    "strictest_zoh",
    "zoh_matrices",
]

Array = NDArray[Any]
_EPS = float(np.finfo(float).eps)
#: Largest ``n + m`` for which ``M`` is enclosed in ball arithmetic (Arb's matrix exponential;
#: about 0.3 s at n = 60). Above it the float ``M`` is judged only where ``||An T||_1 <= 1``.
ZOH_BALL_MAX = 100


@dataclass(frozen=True)
class ZohTolerances:
    """Tolerances of the ZOH-NI check (all positive and finite).

    Attributes
    ----------
    nsd : float
        Factor on the rounding bound of ``lambda_max(Mn)`` (see the module docstring);
        smaller is stricter. Default 1.
    equality : float
        ``||Sn(P A^{-1} B + C^T)||`` may be at most ``equality * ||Cn||`` plus its rounding
        bound; smaller is stricter. Default ``1e-9`` (as the continuous certificate).
    pd : float
        ``P`` needs ``lambda_min(Pn) > max(pd, 20 n eps) ||Pn||``; larger is stricter.
    symmetry : float
        ``||P - P^T|| <= symmetry ||P||``; smaller is stricter.
    sampling : float
        Factor on the rounding bound ``64 (n + m) eps (1 + ||An T||_1)`` within which the
        stored ``A_d``, ``B_d`` must equal the recomputed ones; smaller is stricter.

    Raises
    ------
    ParameterError
        If a tolerance is zero, negative or not a real number.
    NonFiniteError
        If a tolerance is NaN or infinite.
    """

    nsd: float = 1.0
    equality: float = 1e-9
    pd: float = 1e-13
    symmetry: float = 1e-12
    sampling: float = 1.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, int | float | np.floating | np.integer):
                raise ParameterError(f"tolerance {f.name!r}: expected a real number, got {v!r}")
            try:
                x = float(v)
            except OverflowError:
                raise ParameterError(f"tolerance {f.name!r}: the integer is beyond the float "
                                     "range") from None
            if not math.isfinite(x):
                raise NonFiniteError(f"tolerance {f.name!r}: must be finite, got {v!r}")
            if not float(v) > 0.0:
                raise ParameterError(f"tolerance {f.name!r}: must be > 0, got {v!r}")
            object.__setattr__(self, f.name, float(v))

    def to_dict(self) -> dict[str, float]:
        """The tolerances as a JSON-ready dictionary."""
        return asdict(self)


def strictest_zoh(a: ZohTolerances, b: ZohTolerances) -> ZohTolerances:
    """The stricter of two tolerance sets, field by field.

    Parameters
    ----------
    a, b : ZohTolerances
        The two sets (e.g. a file's and the defaults).

    Returns
    -------
    ZohTolerances
        ``min`` of ``nsd``, ``equality``, ``symmetry``, ``sampling``; ``max`` of ``pd``.
    """
    return ZohTolerances(nsd=min(a.nsd, b.nsd), equality=min(a.equality, b.equality),
                         pd=max(a.pd, b.pd), symmetry=min(a.symmetry, b.symmetry),
                         sampling=min(a.sampling, b.sampling))


def check_sample_time(ts: object, name: str = "ts") -> float:
    """Validate a sample time: a positive finite real number.

    Parameters
    ----------
    ts : float
        The sample time in s.
    name : str, optional
        Argument name used in the error message.

    Returns
    -------
    float

    Raises
    ------
    ParameterError
        If ``ts`` is not a real number or not positive.
    NonFiniteError
        If ``ts`` is NaN or infinite.
    """
    if isinstance(ts, bool) or not isinstance(ts, int | float | np.floating | np.integer):
        raise ParameterError(f"argument {name!r}: expected a real number, got {ts!r}")
    v = float(ts)
    if not math.isfinite(v):
        raise NonFiniteError(f"argument {name!r}: must be finite, got {v!r}")
    if not v > 0.0:
        raise ParameterError(f"argument {name!r}: must be > 0, got {v!r}")
    return v


def _pow2(v: Array) -> Array:
    """Nearest powers of two (so scaling by them is exact)."""
    return np.asarray(np.exp2(np.round(np.log2(v))))


def zoh_matrices(A: Array, B: Array, ts: float) -> tuple[Array, Array]:
    """``A_d = e^{A T}`` and ``B_d = int_0^T e^{A s} ds B`` from one matrix exponential.

    ``expm([[A, B], [0, 0]] T) = [[A_d, B_d], [0, I]]``, evaluated after an exact
    (power-of-two) balancing of ``A`` and column scaling of ``B``, which are undone exactly.

    Parameters
    ----------
    A : ndarray, shape (n, n)
        State matrix.
    B : ndarray, shape (n, m)
        Input matrix.
    ts : float
        Sample time ``T`` in s (positive, finite).

    Returns
    -------
    (ndarray, ndarray)
        ``A_d`` of shape ``(n, n)`` and ``B_d`` of shape ``(n, m)``.

    Raises
    ------
    ParameterError
        If ``ts`` is not positive or the exponential overflows (``ts`` too large).
    NonFiniteError
        If ``ts`` is not finite.
    """
    T = check_sample_time(ts)
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float)
    n, m = B.shape
    _, (s, _perm) = sla.matrix_balance(A, permute=False, separate=True)
    s = np.asarray(s, dtype=float)
    Ab = A / s[:, None] * s[None, :]
    Bb = B / s[:, None]
    na = max(float(np.abs(Ab).sum(axis=0).max()), 1e-300)
    cn = np.abs(Bb).sum(axis=0)
    r = _pow2(np.where(cn > 0, na / np.where(cn > 0, cn, 1.0), 1.0))
    Mx = np.zeros((n + m, n + m))
    Mx[:n, :n] = Ab * T
    Mx[:n, n:] = Bb * r[None, :] * T
    with np.errstate(over="ignore", invalid="ignore"):
        E = sla.expm(Mx)
    if not np.all(np.isfinite(E)):
        raise ParameterError(f"argument 'ts': e^(A ts) overflows at ts = {T!r} (the plant "
                             "grows too fast for this sample time)")
    Ad = E[:n, :n] * s[:, None] / s[None, :]
    Bd = E[:n, n:] / r[None, :] * s[:, None]
    return np.asarray(Ad), np.asarray(Bd)


def _norm1(X: Array) -> float:
    return float(np.abs(X).sum(axis=0).max()) if X.size else 0.0


def _norm2_nonneg(X: Array) -> float:
    """2-norm of a symmetric entrywise non-negative matrix (its largest eigenvalue)."""
    return float(np.max(np.abs(np.linalg.eigvalsh(0.5 * (X + X.T)))))


def _rcond(M: Array) -> float:
    from scipy.linalg import lapack

    lu, _piv, info = lapack.dgetrf(M)
    if info > 0:
        return 0.0
    rc, _ = lapack.dgecon(lu, float(np.abs(M).sum(axis=0).max()), norm="1")
    return float(rc)


@dataclass(frozen=True)
class ZohCheck:
    """Result of :func:`check_zoh`: the report, margins and residuals.

    Attributes
    ----------
    report : VerificationReport
        The named checks.
    margins : dict
        ``p_min_eig`` (``lambda_min(Pn) / ||Pn||``), ``m_max_eig``
        (``lambda_max(Mn) / ||N||``, and the larger of it and ``lambda_max(M') / ||N'||`` in
        the storage coordinates for ``n + m <= ZOH_BALL_MAX``), ``m_bound`` (its accepted
        limit), ``m_second_eig``
        (the largest eigenvalue of ``Mn`` on the complement of the equilibria, relative: how
        strictly the sampled plant dissipates), ``a_rcond``.
    residuals : dict
        ``equality`` (lossless equilibria), ``symmetry_P``, ``sampling`` (stored vs
        recomputed ``A_d``, ``B_d``; absent when none were given).
    """

    report: VerificationReport
    margins: dict[str, float]
    residuals: dict[str, float]


def _fail(checks: list[Check], chk: Check) -> ZohCheck:
    return ZohCheck(VerificationReport(False, (*checks, chk)), {}, {})


def check_zoh(plant: Plant, ts: float, P: Array, tol: ZohTolerances | None = None, *,
              A_d: Array | None = None, B_d: Array | None = None) -> ZohCheck:
    """Decide whether ``V = x^T P x / 2`` proves the ZOH sampling of ``plant`` ZOH-NI.

    Parameters
    ----------
    plant : Plant
        The continuous-time plant (``D = 0``).
    ts : float
        Sample time ``T`` in s.
    P : ndarray, shape (n, n)
        The storage matrix.
    tol : ZohTolerances, optional
        Tolerances (default :class:`ZohTolerances` ``()``).
    A_d, B_d : ndarray, optional
        A stored sampled plant; when given it must equal the recomputed ZOH sampling within
        the rounding bound (check ``sampled plant = ZOH(plant, ts)``). The ZOH-NI test
        itself always uses the recomputed matrices.

    Returns
    -------
    ZohCheck

    Raises
    ------
    ParameterError
        If ``ts`` is not positive or too large for the exponential.
    NonFiniteError
        If ``ts`` is not finite.

    References
    ----------
    K. Shi, I. R. Petersen, I. G. Vladimirov, "Discrete-time negative imaginary systems from
    ZOH sampling", MTNS 2024 (arXiv 2312.05419): the definition of ZOH-NI. The linear test
    and the rounding bound are derived for this project (module docstring).
    """
    plant = _as_plant(plant)
    tol = tol or ZohTolerances()
    T = check_sample_time(ts)
    A, B, C, D = plant.A, plant.B, plant.C, plant.D
    n, m = plant.n_states, plant.n_io
    checks: list[Check] = []
    dz = float(np.max(np.abs(D)))
    checks.append(Check("D = 0", dz, 0.0, dz == 0.0, "max |D| (the ZOH-NI supply needs D = 0)"))
    P = np.asarray(P, dtype=float)
    if P.shape != (n, n) or not np.all(np.isfinite(P)):
        return _fail(checks, Check("P shape", math.nan, 0.0, False,
                                   f"P must be a finite {n}x{n} matrix"))
    Ad, Bd = zoh_matrices(A, B, T)
    sampling_res: float | None = None
    if A_d is not None or B_d is not None:
        try:
            Ads = np.asarray(A_d, dtype=float)
            Bds = np.asarray(B_d, dtype=float)
        except (TypeError, ValueError):
            return _fail(checks, Check("sampled plant = ZOH(plant, ts)", math.nan, 0.0, False,
                                       "stored A_d, B_d are not real matrices"))
        if Ads.shape != (n, n) or Bds.shape != (n, m) or not (
                np.all(np.isfinite(Ads)) and np.all(np.isfinite(Bds))):
            return _fail(checks, Check("sampled plant = ZOH(plant, ts)", math.nan, 0.0, False,
                                       f"stored A_d, B_d must be finite {n}x{n} and {n}x{m}"))
    asym = float(np.linalg.norm(P - P.T)) / max(float(np.linalg.norm(P)), 1e-300)
    checks.append(Check("P symmetric", asym, tol.symmetry, asym <= tol.symmetry,
                        "||P - P^T|| / ||P||"))
    Ps = 0.5 * (P + P.T)
    d = np.diag(Ps)
    if np.any(d <= 0):
        return _fail(checks, Check("P > 0", float(np.min(d)), 0.0, False,
                                   "P has a non-positive diagonal entry"))
    s = _pow2(1.0 / np.sqrt(d))  # x = S xn: Pn = S P S has its diagonal in [1/2, 2)
    Pn = s[:, None] * Ps * s[None, :]
    An = A * s[None, :] / s[:, None]
    Adn = Ad * s[None, :] / s[:, None]
    Cn = C * s[None, :]
    Bdn0 = Bd / s[:, None]
    # input scaling u = R un: bring the input diagonal of N to [1/2, 2)
    absP = np.abs(Pn)
    nu = (np.abs(Bdn0).T @ absP @ np.abs(Bdn0)).diagonal() + 2.0 * (
        np.abs(Cn) @ np.abs(Bdn0)).diagonal()
    r = _pow2(1.0 / np.sqrt(np.where(nu > 0, nu, 1.0)))
    Bdn = Bdn0 * r[None, :]
    Bn = B / s[:, None] * r[None, :]
    Cn = r[:, None] * Cn  # C always meets u: its rows carry the input scaling
    nT = _norm1(An) * T
    # ---- stored sampled plant
    if A_d is not None or B_d is not None:
        diff = np.hstack([(Ads - Ad) * s[None, :] / s[:, None], (Bds - Bd) / s[:, None]
                          * r[None, :]])
        Abn = np.hstack([Adn, Bdn])
        sampling_res = _norm1(diff) / max(_norm1(Abn), 1e-300)
        c0 = 64 * (n + m) * _EPS
        enc = _sampled_enclosure(An, Bn, T) if n + m <= ZOH_BALL_MAX else None
        if enc is not None:  # against the exact sampling: nothing grows with ||A T||
            stored = np.hstack([Ads * s[None, :] / s[:, None], Bds / s[:, None] * r[None, :]])
            mid, rad = enc
            own = _norm1(np.abs(Abn - mid) + rad)  # how far this machine's expm is off
            worst = _norm1(np.maximum(np.abs(stored - mid) - rad, 0.0)) / max(
                tol.sampling * (2.0 * own + c0 * _norm1(mid)), 1e-300)
            meaning = ("||(|[A_d, B_d]stored - exact| - radius)^+||_1 / (sampling (2 e + 64 "
                       "(n+m) eps ||[A_d, B_d]||_1)), the exact sampling enclosed by Arb's "
                       "matrix exponential, e the distance of the recomputed ZOH(A, B, ts) "
                       "from it (another expm may be off as much again), scaled coordinates")
        else:
            worst = _sampling_ratio(A, An, Abn, diff, T, tol.sampling * c0)
            meaning = ("max over the decoupled blocks k of A of ||rows k of ([A_d, B_d]stored "
                       "- ZOH(A, B, ts))||_1 / (c (1 + ||A_kk T||_1) ||rows k of [A_d, B_d]||_1"
                       " + c ||[A_d, B_d]||_1), c = sampling 64 (n+m) eps, scaled coordinates")
        checks.append(Check("sampled plant = ZOH(plant, ts)", worst, 1.0, worst <= 1.0,
                            meaning))
    # ---- P > 0
    ev_p = np.linalg.eigvalsh(Pn)
    nP = max(float(np.max(np.abs(ev_p))), 1e-300)
    pmin = float(ev_p[0]) / nP
    pd_tol = max(tol.pd, 20 * n * _EPS)
    # the margin, and a proof for the exact data (Rump's test, nicert.ni.enclosures.is_spd)
    pd_ok = pmin > pd_tol and is_spd(0.5 * (Pn + Pn.T))
    checks.append(Check("P > 0", pmin, pd_tol, pd_ok,
                        "lambda_min(Pn) / ||Pn|| above the margin, and Rump's test"))
    # ---- det A != 0 (the equilibria -A^{-1} B v exist)
    arc = _rcond(An)
    rc_tol = 10 * n * _EPS
    checks.append(Check("det A != 0", arc, rc_tol, arc > rc_tol,
                        "LAPACK estimate of 1 / cond_1(An), above 10 n eps"))
    if arc <= rc_tol:
        return ZohCheck(VerificationReport(False, tuple(checks)), {"p_min_eig": pmin,
                                                                   "a_rcond": arc}, {})
    # ---- lossless equilibria: P A^{-1} B + C^T = 0 (necessary for M <= 0)
    Z = np.linalg.solve(An, Bn)
    ball = n + m <= ZOH_BALL_MAX
    eq_chk = _equality_check(An, Bn, Cn, Pn, Z, arc, tol, ball)
    checks.append(eq_chk)
    eq = eq_chk.value
    # ---- M <= 0
    Ab = np.hstack([Adn, Bdn])
    Mn, nN = _dissipation_form(Ab, Pn, Cn)
    lim = tol.nsd * 8 * (n + m) * _EPS
    if ball:  # lambda_max of the exact M (the exponential enclosed): no expm error term
        W = _storage_coordinates(Pn, m)
        ups = _m_max_upper(An, Bn, Cn, Pn, T, W)
        mmax = ups[0] / nN if math.isfinite(ups[0]) else math.inf
        m_ok = within(ups[0], lim, nN, 0.0)
        if W is None:
            mstore, m_ok = math.inf, False
            meaning = ("refused: no float Cholesky factor of Pn with a non-zero diagonal, so M "
                       "cannot be judged in the coordinates where the storage is the identity")
        else:
            nW = max(_dissipation_form(_moved(Ab, W, n), _congruent(Pn, W[:n, :n]),
                                       Cn @ W[:n, :n])[1], 1e-300)
            mstore = ups[1] / nW if math.isfinite(ups[1]) else math.inf
            m_ok = m_ok and within(ups[1], lim, nW, 0.0)
            meaning = ("max over two coordinates of an upper bound of lambda_max(M) for the exact "
                       "data (A_d, B_d and M enclosed in ball arithmetic) / ||N||_2: the scaled "
                       "coordinates (Mn, N) and the storage coordinates x = S Tt x' with Tt = "
                       "L^-T, L a float Cholesky factor of Pn (M' = W^T Mn W, W = blkdiag(Tt, I) "
                       "exact, N' of the moved data); limit nsd * 8 (n+m) eps")
        mmax = max(mmax, mstore)
    else:  # float M: the expm error is the documented accuracy, trusted only for ||An T|| <= 1
        mmax = float(np.linalg.eigvalsh(Mn)[-1]) / nN
        lim = lim * (1.0 + nT)
        meaning = ("lambda_max(Mn) / ||N||_2, limit nsd * 8 (n+m) eps (1 + ||An T||_1); only "
                   f"for ||An T||_1 <= 1 above n + m = {ZOH_BALL_MAX} (the expm error of a fast "
                   "mode is not bounded)")
        m_ok = nT <= 1.0 and within(float(np.linalg.eigvalsh(Mn)[-1]),
                                    tol.nsd * 8 * (n + m) * _EPS * (1.0 + nT), nN, 0.0)
    checks.append(Check("ZOH-NI: M <= 0", mmax, lim, m_ok, meaning))
    # informative: M on the complement of the equilibria k = (-A^{-1}B v, v)
    K = np.vstack([-Z, np.eye(m)])
    Q, _ = np.linalg.qr(K, mode="complete")
    Qc = Q[:, m:]
    second = float(np.linalg.eigvalsh(Qc.T @ Mn @ Qc)[-1]) / nN if n > 0 else 0.0
    report = VerificationReport(all(c.passed for c in checks), tuple(checks))
    margins = {"p_min_eig": pmin, "m_max_eig": mmax, "m_bound": lim,
               "m_second_eig": second, "a_rcond": arc}
    residuals = {"equality": eq, "symmetry_P": asym}
    if sampling_res is not None:
        residuals["sampling"] = sampling_res
    return ZohCheck(report, margins, residuals)


def _dissipation_form(Ab: Array, Pn: Array, Cn: Array) -> tuple[Array, float]:
    """The float ``Mn`` of ``Ab = [A_dn, B_dn]``, ``Pn``, ``Cn`` and ``||N||_2`` (the scale of
    its terms, module docstring), both in the coordinates the data are given in."""
    n = Pn.shape[0]
    Em = Ab[:, :n] - np.eye(n)
    Bd = Ab[:, n:]
    CE = Cn @ Em
    CB = Cn @ Bd
    J = np.zeros((Ab.shape[1], Ab.shape[1]))
    J[:n, :n] = Pn
    J[:n, n:] = CE.T
    J[n:, :n] = CE
    J[n:, n:] = CB + CB.T
    Mn = Ab.T @ (Pn @ Ab) - J
    absP = np.abs(Pn)
    absJ = np.zeros_like(J)
    absJ[:n, :n] = absP
    aCE = np.abs(Cn) @ np.abs(Em)
    absJ[:n, n:] = aCE.T
    absJ[n:, :n] = aCE
    absJ[n:, n:] = 2.0 * (np.abs(Cn) @ np.abs(Bd))
    N = np.abs(Ab).T @ absP @ np.abs(Ab) + absJ
    return 0.5 * (Mn + Mn.T), max(_norm2_nonneg(N), 1e-300)


def _storage_coordinates(Pn: Array, m: int) -> Array | None:
    """``W = blkdiag(Tt, I_m)`` with ``Tt = L^-T`` (``L`` a float Cholesky factor of ``Pn``),
    the coordinates ``xn = Tt x'`` in which the storage is close to the identity.

    ``Tt`` is exactly upper triangular with a non-zero diagonal, so it is nonsingular (its
    determinant is the product of the diagonal) and ``M' = W^T M W`` has the inertia of
    ``M`` (Sylvester's law): ``M' <= 0`` iff ``M <= 0``. ``None`` if ``Pn`` has no float
    Cholesky factor or ``Tt`` is not finite with a non-zero diagonal.
    """
    n = Pn.shape[0]
    try:
        L = np.linalg.cholesky(0.5 * (Pn + Pn.T))
        Li = np.tril(sla.solve_triangular(L, np.eye(n), lower=True))
    except (np.linalg.LinAlgError, ValueError):
        return None
    Tt = np.ascontiguousarray(Li.T)
    if not (np.all(np.isfinite(Tt)) and np.all(np.diag(Tt) != 0.0)):
        return None
    W = np.eye(n + m)
    W[:n, :n] = Tt
    return W


def _congruent(Pn: Array, Tt: Array) -> Array:
    """``Tt^T Pn Tt`` (symmetrized float)."""
    X = Tt.T @ Pn @ Tt
    return 0.5 * (X + X.T)


def _moved(Ab: Array, W: Array, n: int) -> Array:
    """``[A_d', B_d'] = Tt^-1 [A_dn, B_dn] W`` (float, for the margin ``N'`` only)."""
    return np.asarray(sla.solve_triangular(W[:n, :n], Ab @ W, lower=False))


def _sampling_ratio(A: Array, An: Array, Abn: Array, diff: Array, T: float, c: float) -> float:
    """Largest ratio of a block's stored-minus-recomputed rows to what that block allows.

    The rows of ``[A_d, B_d]`` of an exactly decoupled block ``k`` of ``A`` depend on that
    block alone, so each is judged by the documented accuracy of the exponential of *its*
    ``A_kk T``: ``c (1 + ||A_kk T||_1) ||rows k||_1``, plus ``c ||[A_d, B_d]||_1`` (the
    rounding level of the whole, not grown by any ``||A T||``). The earlier bound
    ``c (1 + ||An T||_1) ||[A_d, B_d]||_1`` of the whole was inflated 5e7-fold by a 1e8 rad/s
    lag at ``T = 0.5`` and accepted a stored ``A_d`` whose slow block was off by 1e-6.
    """
    floor = c * _norm1(Abn)
    worst = 0.0
    for idx in components(A, A):
        lim = c * (1.0 + _norm1(An[np.ix_(idx, idx)]) * T) * _norm1(Abn[idx]) + floor
        res = _norm1(diff[idx])
        worst = max(worst, res / lim if lim > 0 else (math.inf if res > 0 else 0.0))
    return worst


def _equality_check(An: Array, Bn: Array, Cn: Array, Pn: Array, Z: Array, arc: float,
                    tol: ZohTolerances, ball: bool) -> Check:
    """``P A^{-1} B + C^T = 0`` within ``equality`` of ``C^T``, as a whole and per mode.

    The residual ``R = Pn An^{-1} Bn + Cn^T`` is enclosed in ball arithmetic (``ball``: a
    verified solve) or, above :data:`ZOH_BALL_MAX`, bounded to first order by
    ``8 (n+m) eps cond_1(An) |Pn| |Z|`` (``Z`` the float solve). The level a floating-point
    ``P`` can reach, ``2 gamma_{n+1} |Pn| |Z|``, is always allowed. Per mode: the rows
    ``v_k^T`` of the right eigenvectors of each decoupled block of ``An`` (the output vectors
    ``Cn v_k`` are what the equality fixes), so a fast lag cannot dilute a slow mode's
    tolerance (:func:`nicert.ni.check.relative_residual`).
    """
    n, m = Bn.shape
    name = "lossless equilibria P A^-1 B + C^T = 0"
    aPZ = np.abs(Pn) @ np.abs(Z)
    level = 2.0 * gamma(n + 1) * aPZ
    enc = _equality_ball(An, Bn, Cn, Pn) if ball else None
    if enc is None:
        mid = Pn @ Z + Cn.T
        rad = 8 * (n + m) * _EPS * (1.0 / arc) * aPZ
        how = "first-order bound with cond(An)"
    else:
        mid, rad = enc
        how = "enclosed for the exact data"
    blocks = modal_rows(An.T, An.T)
    if not blocks:
        return Check(name, math.inf, tol.equality, False,
                     "the modes' eigenvectors could not be computed")
    ok, rel = relative_residual(mid, rad, Cn.T, level, tol.equality, blocks)
    return Check(name, rel, tol.equality, ok,
                 f"max over the whole and each mode k of (||v_k^T S(PA^-1B + C^T)|| ({how}) - "
                 "the rounding level of a float P) / ||C S v_k||, v_k the right eigenvectors "
                 "of each decoupled block")


def _equality_ball(An: Array, Bn: Array, Cn: Array, Pn: Array) -> tuple[Array, Array] | None:
    """Enclosure of ``Pn An^{-1} Bn + Cn^T`` (None when the ball solve fails)."""
    with precision(PREC):
        try:
            Zb = arb(An).solve(arb(Bn))
        except (ZeroDivisionError, ValueError, ArithmeticError):
            return None
        mid, rad = ball_to_numpy(arb(Pn) * Zb + arb(Cn.T))
    if not (np.all(np.isfinite(mid)) and np.all(np.isfinite(rad))):
        return None
    return mid, rad


def _sampled_ball(An: Array, Bn: Array, T: float) -> flint.arb_mat:
    """``[A_dn, B_dn]``, the first ``n`` rows of ``expm([[An, Bn], [0, 0]] T)``, by Arb's
    rigorous matrix exponential at the current precision."""
    n, m = Bn.shape
    k = n + m
    X = np.zeros((k, k))
    X[:n, :n] = An
    X[:n, n:] = Bn
    E = (arb(X) * flint.arb(T)).exp()
    return flint.arb_mat(n, k, [E[i, j] for i in range(n) for j in range(k)])


def _sampled_enclosure(An: Array, Bn: Array, T: float) -> tuple[Array, Array] | None:
    """Midpoints and radii of the exact ``[A_dn, B_dn]`` (None if not finite)."""
    with precision(PREC):
        mid, rad = ball_to_numpy(_sampled_ball(An, Bn, T))
    if not (np.all(np.isfinite(mid)) and np.all(np.isfinite(rad))):
        return None
    return mid, rad


def _m_max_upper(An: Array, Bn: Array, Cn: Array, Pn: Array, T: float,
                 W: Array | None = None) -> list[float]:
    """Upper bounds of ``lambda_max`` of the exact ``Mn`` and ``W^T Mn W`` (``inf`` if not
    enclosed; the second only when ``W`` is given, an exact float matrix).

    ``expm([[An, Bn], [0, 0]] T) = [[A_dn, B_dn], [0, I]]`` is enclosed by Arb's
    rigorous matrix exponential, and ``M = Ab^T Pn Ab - E^T Pn E - L G - G^T L^T`` (``Ab =
    [A_dn, B_dn]``, ``E = [I, 0]``, ``G = Cn (Ab - E)``, ``L = [0; I_m]``) in ball arithmetic,
    then ``W^T M W``. The precision doubles (from 128 to 1024 bits) until the radii are below
    ``2^-20 eps`` of each matrix's size. Then ``lambda_max <= lambda_max(mid) + ||rad||_F +
    (n + m) u ||mid||`` (Weyl, the symmetric eigensolver's backward error).
    """
    n, m = Bn.shape
    k = n + m
    prec = 128
    while prec <= 1024:
        with precision(prec):
            Ab = _sampled_ball(An, Bn, T)
            Sel = flint.arb_mat(n, k, [1.0 if i == j else 0.0 for i in range(n)
                                       for j in range(k)])
            Pb = arb(Pn)
            G = arb(Cn) * (Ab - Sel)
            L = flint.arb_mat(k, m, [1.0 if i == n + j else 0.0 for i in range(k)
                                     for j in range(m)])
            LG = L * G
            M = Ab.transpose() * Pb * Ab - Sel.transpose() * Pb * Sel - LG - LG.transpose()
            mats = [ball_to_numpy(M)]
            if W is not None:
                Wb = arb(W)
                mats.append(ball_to_numpy(Wb.transpose() * M * Wb))
        if not all(np.all(np.isfinite(x)) for mr in mats for x in mr):
            return [math.inf] * len(mats)
        if all(float(np.max(rad)) <= 2.0 ** -20 * _EPS * max(float(np.max(np.abs(mid))), 1e-300)
               for mid, rad in mats):
            break
        prec *= 2
    out = []
    for mid, rad in mats:
        mid = 0.5 * (mid + mid.T)
        ev = np.linalg.eigvalsh(mid)
        nm = float(np.max(np.abs(ev)))
        out.append((float(ev[-1]) + float(fro_upper(rad)) * (1 + 4 * _EPS)
                    + k * _EPS * nm) * (1 + 4 * _EPS))
    return out


def _as_plant(plant: object) -> Plant:
    if not isinstance(plant, Plant):
        raise ParameterError(f"argument 'plant': expected a nicert.Plant, got "
                             f"{type(plant).__name__}")
    return plant
