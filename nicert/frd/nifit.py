"""NI-constrained fit of measured data: :func:`fit_ni` and its result :class:`NIFit`.

The model class is NI by construction (``frd-fit-and-repair.md``, section 1)::

    G(s) = D + sum_k R_k / (s^2 + 2 zeta_k omega_k s + omega_k^2) + sum_l Q_l / (s + a_l)

with ``R_k = R_k^T >= 0``, ``Q_l = Q_l^T >= 0``, ``zeta_k > 0``, ``a_l > 0`` and ``D = D^T``
(``D = 0`` unless ``feedthrough=True``: Theorem 2's loop needs ``D = 0``).

1. Poles by relaxed vector fitting (:mod:`nicert.frd.vectfit`) on the weighted data, started at
   the resonance peaks; unstable poles reflected, complex poles in pairs.
2. With the poles fixed the residues enter linearly: a least-squares problem with
   ``R_k >= 0`` -- bounded least squares (``scipy.optimize.lsq_linear``, BVLS) for SISO, a
   semidefinite program in cvxpy + Clarabel for MIMO (skipped when the unconstrained
   symmetric solution is already PSD, which is then the optimum):
   :func:`nicert.ni.psdfit.fit_psd_residues`, shared with the repair's re-fit.
3. Residues are projected onto the PSD cone and eigenvalues below ``RANK_TOL`` times the
   largest of their matrix dropped (a stated strict margin: every kept direction has a
   positive gain); a mode with nothing left is dropped.
4. The model is realized in mechanical coordinates and handed to :func:`nicert.certify`,
   like any plant. ``NIFit.certificate`` is the checker's verdict; the fit never claims NI on
   its own. If the checker does not say ``ni``, the fit is redone with the stricter margins of
   :data:`MARGINS` (merge close poles, drop small residue directions, floor the damping, then
   no first-order lags) until it does; the margins used are in ``NIFit.notes``, and a fit that
   never certifies keeps the checker's verdict.

**Weights.** The relative error ``||G_fit - G|| / ||G||`` is minimised with weight 1 on the
points the screen finds consistent with NI (``ni`` or ``undecided``) and 0 on points violated
beyond noise: the fit does not chase a delay. ``weight=`` replaces these band weights.

**Order** (``n_modes=None``): start at the number of resonance peaks on the consistent points
(at least 1, at most :data:`MAX_START` and what the points allow) and add a mode while the
weighted RMS relative error exceeds twice the noise
level and the added mode lowers it by at least 20 %, up to :data:`MAX_EXTRA_MODES` extra.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from nicert.errors import ParameterError
from nicert.frd.data import FRD, as_frd
from nicert.frd.errors import TooFewPointsError
from nicert.frd.peaks import peak_indices
from nicert.frd.screen import FRDScreen, screen_frd
from nicert.frd.vectfit import relocate_poles, starting_poles
from nicert.models.plant import Plant
from nicert.ni.psdfit import fit_psd_residues, ni_basis

__all__ = ["FitError", "NIFit", "NILag", "NIMode", "fit_ni", "modal_plant", "modal_response"]

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]

#: Eigenvalues of a residue below this fraction of its largest are dropped (strict margin).
RANK_TOL = 1e-9
#: Poles closer than this (relative) are merged before the residue fit (else the realization
#: would be nearly non-minimal).
MERGE_TOL = 1e-6
#: Largest number of modes added beyond the peak count when ``n_modes`` is None.
MAX_EXTRA_MODES = 4
#: Largest number of modes.
MAX_MODES = 40
#: Largest starting order of the order rule (peaks beyond it are noise or need n_modes=).
MAX_START = 20


@dataclass(frozen=True)
class NIMode:
    """A resonant term ``R / (s^2 + 2 zeta omega s + omega^2)`` of the fit.

    Attributes
    ----------
    omega : float
        Natural frequency in rad/s.
    zeta : float
        Damping ratio (positive).
    gain : ndarray, shape (m, m)
        ``R``, symmetric positive semidefinite.
    """

    omega: float
    zeta: float
    gain: Array

    @property
    def hz(self) -> float:
        """Natural frequency in Hz."""
        return self.omega / (2.0 * math.pi)

    @property
    def static_gain(self) -> Array:
        """``R / omega^2``: the mode's contribution to ``G(0)``."""
        return np.asarray(self.gain / self.omega**2)


@dataclass(frozen=True)
class NILag:
    """A first-order term ``Q / (s + a)`` of the fit (``a > 0``, ``Q >= 0``).

    Attributes
    ----------
    a : float
        Corner in rad/s.
    gain : ndarray, shape (m, m)
        ``Q``.
    """

    a: float
    gain: Array


@dataclass(frozen=True)
class FitError:
    """Relative error of the fit per point, summarised inside and outside the NI bands.

    Attributes
    ----------
    relative : ndarray, shape (N,)
        ``||G_fit(j w_i) - G_i||_F / ||G_i||_F``.
    rms_ni, max_ni : float
        RMS and largest relative error on the points consistent with NI (screen label
        ``ni`` or ``undecided``).
    rms_violated, max_violated : float
        The same on the points violated beyond noise (NaN without such points).
    n_ni, n_violated : int
        Number of points in each set.
    """

    relative: Array
    rms_ni: float
    max_ni: float
    rms_violated: float
    max_violated: float
    n_ni: int
    n_violated: int


@dataclass(frozen=True, eq=False)
class NIFit:
    """Result of :func:`fit_ni`.

    Attributes
    ----------
    plant : Plant
        The fitted model, NI by construction (mechanical coordinates).
    certificate : NICertificate
        Verdict of :func:`nicert.certify` on ``plant``; the fit counts as NI only if it says
        ``ni``.
    modes : tuple of NIMode
        Resonant terms by frequency.
    lags : tuple of NILag
        First-order terms.
    D : ndarray, shape (m, m)
        Feedthrough (zero unless fitted).
    error : FitError
        Relative error per point, in and out of the NI bands.
    screen : FRDScreen
        The screen of the fitted data (its bands gave the weights).
    frd : FRD
        The data fitted (after ``band``).
    weights : ndarray, shape (N,)
        Weight of each point in the fit (before the relative scaling).
    order_trace : tuple of (int, float)
        ``(n_modes, weighted RMS error)`` of every order tried.
    message : str
        What was done (weights, dropped terms, order rule).
    """

    plant: Plant
    certificate: Any
    modes: tuple[NIMode, ...]
    lags: tuple[NILag, ...]
    D: Array
    error: FitError
    screen: FRDScreen
    frd: FRD
    weights: Array
    order_trace: tuple[tuple[int, float], ...]
    message: str
    vf_iterations: int = 0
    notes: tuple[str, ...] = field(default=())

    @property
    def certified(self) -> bool:
        """Whether the sound checker certified the model NI."""
        return str(getattr(self.certificate, "status", "")) == "ni"

    @property
    def n_modes(self) -> int:
        """Number of resonant terms."""
        return len(self.modes)

    def response(self, omega: ArrayLike) -> CArray:
        """The model's ``G(j omega)``, shape ``(k, m, m)``.

        Parameters
        ----------
        omega : array_like, shape (k,)
            Frequencies in rad/s.

        Returns
        -------
        ndarray of complex, shape (k, m, m)
        """
        return modal_response(self.modes, self.lags, self.D, np.asarray(omega, dtype=float))

    def dc_gain(self) -> Array:
        """``G(0) = D + sum R_k / omega_k^2 + sum Q_l / a_l``, shape ``(m, m)``."""
        g = np.array(self.D, dtype=float)
        for md in self.modes:
            g = g + md.static_gain
        for lg in self.lags:
            g = g + lg.gain / lg.a
        return np.asarray(g)


def modal_response(modes: tuple[NIMode, ...], lags: tuple[NILag, ...], D: Array,
                   omega: Array) -> CArray:
    """``D + sum R_k / (s^2 + 2 zeta omega s + omega^2) + sum Q_l / (s + a_l)`` at ``j omega``.

    Parameters
    ----------
    modes : tuple of NIMode
        Resonant terms.
    lags : tuple of NILag
        First-order terms.
    D : ndarray, shape (m, m)
        Feedthrough.
    omega : ndarray, shape (k,)
        Frequencies in rad/s.

    Returns
    -------
    ndarray of complex, shape (k, m, m)
    """
    s = 1j * omega
    out = np.broadcast_to(D.astype(complex), (omega.size, *D.shape)).copy()
    for md in modes:
        out += (1.0 / (s * s + 2 * md.zeta * md.omega * s + md.omega**2))[:, None, None] \
            * md.gain
    for lg in lags:
        out += (1.0 / (s + lg.a))[:, None, None] * lg.gain
    return out


def _factor(R: Array) -> Array:
    """``V`` with ``R = V V^T`` (eigenvalues below ``RANK_TOL`` of the largest dropped)."""
    lam, U = np.linalg.eigh(0.5 * (R + R.T))
    top = float(lam[-1]) if lam.size else 0.0
    keep = lam > RANK_TOL * top if top > 0 else np.zeros(lam.size, dtype=bool)
    return np.asarray(U[:, keep] * np.sqrt(lam[keep]))


def modal_plant(modes: tuple[NIMode, ...], lags: tuple[NILag, ...], D: Array, *,
                name: str = "ni-fit") -> Plant:
    """Realize the modal model in mechanical coordinates ``[q; dq/dt]`` (then the lags).

    Mode ``k`` with ``R_k = V_k V_k^T`` (``V_k`` of full column rank ``r_k``) has ``r_k``
    coordinates: ``q'' = -omega_k^2 q - 2 zeta_k omega_k q' + V_k^T u`` and ``y = V_k q``; a
    lag ``Q = W W^T`` has ``x' = -a x + W^T u``, ``y = W x``.

    Parameters
    ----------
    modes : tuple of NIMode
        Resonant terms (PSD gains).
    lags : tuple of NILag
        First-order terms (PSD gains).
    D : ndarray, shape (m, m)
        Symmetric feedthrough.
    name : str, optional
        Plant label.

    Returns
    -------
    Plant

    Raises
    ------
    ParameterError
        If no term has a nonzero gain.
    """
    m = D.shape[0]
    Vs = [_factor(md.gain) for md in modes]
    Ws = [_factor(lg.gain) for lg in lags]
    nq = sum(V.shape[1] for V in Vs)
    nl = sum(W.shape[1] for W in Ws)
    n = 2 * nq + nl
    if n == 0:
        raise ParameterError("argument 'modes': every term has a zero gain; nothing to "
                             "realize")
    A = np.zeros((n, n))
    B = np.zeros((n, m))
    C = np.zeros((m, n))
    k = 0
    for md, V in zip(modes, Vs, strict=True):
        r = V.shape[1]
        q, v = slice(k, k + r), slice(nq + k, nq + k + r)
        A[q, v] = np.eye(r)
        A[v, q] = -md.omega**2 * np.eye(r)
        A[v, v] = -2.0 * md.zeta * md.omega * np.eye(r)
        B[v, :] = V.T
        C[:, q] = V
        k += r
    k = 2 * nq
    for lg, W in zip(lags, Ws, strict=True):
        r = W.shape[1]
        sl = slice(k, k + r)
        A[sl, sl] = -lg.a * np.eye(r)
        B[sl, :] = W.T
        C[:, sl] = W
        k += r
    Dsym = 0.5 * (D + D.T)
    return Plant(A, B, C, Dsym, name=name)


# --------------------------------------------------------------------------- residues
def _merge(poles: CArray, tol: float = MERGE_TOL, zeta_min: float = 0.0) -> CArray:
    """Drop poles within ``tol`` (relative) of an earlier one; raise damping to ``zeta_min``."""
    kept: list[complex] = []
    for a in poles:
        if a.imag < 0:
            continue
        if a.imag > 0 and -a.real < zeta_min * abs(a):
            a = abs(a) * complex(-zeta_min, math.sqrt(1.0 - zeta_min**2))
        if any(abs(a - b) <= tol * abs(a) for b in kept):
            continue
        kept.append(complex(a))
    return np.asarray(kept, dtype=complex)


# --------------------------------------------------------------------------- the fit
@dataclass(frozen=True)
class _Trial:
    modes: tuple[NIMode, ...]
    lags: tuple[NILag, ...]
    D: Array
    rms: float
    iterations: int


def _entries(G: CArray) -> CArray:
    return np.asarray(G.reshape(G.shape[0], -1))


@dataclass(frozen=True)
class _Setup:
    d: FRD
    w: Array
    peaks_w: Array
    feedthrough: bool
    w0: float
    gscale: float


#: Margins tried in turn when the checker does not certify a fit: (pole merge tolerance,
#: residue rank tolerance, damping floor, first-order lags allowed). The first is the default
#: fit; without lags the model is purely mechanical (``M = I``, collocated), the structure the
#: checker's first route proves directly when the natural frequencies are distinct, which the
#: last rung forces (each residue keeps only its dominant direction, rank 1).
MARGINS: tuple[tuple[float, float, float, bool], ...] = (
    (MERGE_TOL, RANK_TOL, 0.0, True), (1e-4, 1e-7, 1e-6, True), (1e-4, 1e-7, 1e-6, False),
    (1e-2, 1e-5, 1e-4, False), (5e-2, 1e-3, 1e-3, False), (5e-2, 1.0 - 1e-9, 1e-3, False))


def _poles(st: _Setup, n: int) -> tuple[CArray, int]:
    """Vector-fitting poles (normalised frequency) for ``n`` modes, and the iterations."""
    s = 1j * st.d.omega / st.w0
    mask = st.w > 0
    lo, hi = float(st.d.omega[mask].min()) / st.w0, float(st.d.omega[mask].max()) / st.w0
    start = starting_poles(lo, hi, n, at=st.peaks_w / st.w0)
    vf = relocate_poles(s, _entries(st.d.G) / st.gscale, st.w, start)
    return vf.poles, vf.iterations


def _truncate(X: Array, rank_tol: float) -> Array:
    lam, U = np.linalg.eigh(0.5 * (X + X.T))
    top = float(lam[-1]) if lam.size else 0.0
    keep = lam > rank_tol * top if top > 0 else np.zeros(lam.size, dtype=bool)
    return np.asarray((U[:, keep] * lam[keep]) @ U[:, keep].T)


def _assemble(st: _Setup, vf_poles: CArray, iterations: int,
              margin: tuple[float, float, float, bool] = MARGINS[0]) -> _Trial:
    d, w0, gscale = st.d, st.w0, st.gscale
    s = 1j * d.omega / w0
    poles = _merge(vf_poles if margin[3] else vf_poles[vf_poles.imag > 0], margin[0],
                   margin[2])
    Phi, terms = ni_basis(s, poles)
    Xs, D = fit_psd_residues(Phi, _entries(d.G) / gscale, st.w, d.m, st.feedthrough)
    modes = []
    lags = []
    for (kind, wn, z), X in zip(terms, Xs, strict=True):
        gain = _truncate(X * gscale, margin[1])
        if not np.any(gain):
            continue
        if kind == "mode":
            modes.append(NIMode(omega=wn * w0, zeta=z, gain=gain * w0**2))
        else:
            lags.append(NILag(a=wn * w0, gain=gain * w0))
    modes.sort(key=lambda md: md.omega)
    Dg = np.asarray(D * gscale)
    fit = modal_response(tuple(modes), tuple(lags), Dg, d.omega)
    rel = np.linalg.norm(fit - d.G, axis=(1, 2)) / np.linalg.norm(d.G, axis=(1, 2))
    ww = st.w * np.linalg.norm(d.G, axis=(1, 2))  # undo the relative scaling
    rms = float(np.sqrt(np.sum((ww * rel) ** 2) / np.sum(ww**2)))
    return _Trial(tuple(modes), tuple(lags), Dg, rms, iterations)


def _fit_order(st: _Setup, n: int) -> tuple[_Trial, CArray]:
    poles, it = _poles(st, n)
    return _assemble(st, poles, it), poles


def _error(rel: Array, consistent: NDArray[np.bool_]) -> FitError:
    def stats(mask: NDArray[np.bool_]) -> tuple[float, float]:
        if not mask.any():
            return math.nan, math.nan
        return float(np.sqrt(np.mean(rel[mask] ** 2))), float(np.max(rel[mask]))

    rn, mn = stats(consistent)
    rv, mv = stats(~consistent)
    return FitError(relative=rel, rms_ni=rn, max_ni=mn, rms_violated=rv, max_violated=mv,
                    n_ni=int(consistent.sum()), n_violated=int((~consistent).sum()))


def _weights(d: FRD, screen: FRDScreen, weight: ArrayLike | None) -> Array:
    if weight is None:
        return screen.weights()
    if isinstance(weight, bool):
        raise ParameterError("argument 'weight': expected one non-negative number per point")
    w = np.asarray(weight, dtype=float)
    if w.ndim == 0:
        w = np.full(d.n_points, float(w))
    if w.shape != (d.n_points,):
        raise ParameterError(f"argument 'weight': expected {d.n_points} values, got shape "
                             f"{w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise ParameterError("argument 'weight': values must be finite and >= 0")
    return w


def fit_ni(frd: Any, *, n_modes: int | None = None, band: tuple[float, float] | None = None,
           weight: ArrayLike | None = None, sigma: ArrayLike | None = None,
           feedthrough: bool = False,
           progress: Callable[[int, float], None] | None = None) -> NIFit:
    """Fit an NI model to measured data and certify it with the sound checker.

    Parameters
    ----------
    frd : FRD or control.FrequencyResponseData
        The data (square).
    n_modes : int, optional
        Number of resonant modes; by default chosen by the rule of the module docstring.
    band : tuple of float, optional
        ``(f_lo, f_hi)`` in Hz: fit only the points inside.
    weight : float or array_like of shape (N,), optional
        Non-negative weight per point of the (band-restricted) data, replacing the screen's
        band weights (1 on points consistent with NI, 0 on violated ones).
    sigma : float or array_like, optional
        Relative noise level for the screen (see :func:`screen_frd`).
    feedthrough : bool, optional
        Fit a symmetric ``D`` (default False: ``D = 0``, as the HIGS loop of Theorem 2
        needs).
    progress : callable, optional
        Called as ``progress(n_modes, rms)`` after each order tried (for a progress bar).

    Returns
    -------
    NIFit
        The model, the checker's certificate, the modes and the errors.

    Raises
    ------
    ParameterError
        If an argument is invalid, or every weight is zero.
    TooFewPointsError
        If the weighted points are too few for the order.

    References
    ----------
    ``frd-fit-and-repair.md`` sections 1 and 3; Gustavsen and Semlyen (1999).
    """
    from nicert.ni.pipeline import certify

    d = as_frd(frd)
    if band is not None:
        try:
            lo, hi = (float(b) for b in band)
        except (TypeError, ValueError):
            raise ParameterError(f"argument 'band': expected (f_lo, f_hi) in Hz, got "
                                 f"{band!r}") from None
        d = d.restrict((2 * math.pi * lo, 2 * math.pi * hi))
    if n_modes is not None and (isinstance(n_modes, bool) or not isinstance(
            n_modes, int | np.integer) or not 1 <= int(n_modes) <= MAX_MODES):
        raise ParameterError(f"argument 'n_modes': expected an integer in [1, {MAX_MODES}], "
                             f"got {n_modes!r}")
    if not isinstance(feedthrough, bool):
        raise ParameterError(f"argument 'feedthrough': expected a bool, got {feedthrough!r}")
    screen = screen_frd(d, sigma)
    wband = _weights(d, screen, weight)
    if not np.any(wband > 0):
        raise ParameterError("argument 'weight': every weight is zero (no point consistent "
                             "with NI to fit)")
    nrm = np.linalg.norm(d.G, axis=(1, 2))
    w = wband / nrm
    w0 = float(d.omega.max())
    gscale = float(np.median(nrm[wband > 0]))
    pk = peak_indices(d.response)
    pk = pk[wband[pk] > 0] if pk.size else pk
    peaks_w = d.omega[pk]
    n_eff = int(np.count_nonzero(wband))
    sig = float(np.sqrt(np.mean(screen.sigma[wband > 0] ** 2)))

    st = _Setup(d, w, peaks_w, feedthrough, w0, gscale)

    def check_points(n: int) -> None:
        unknowns = n * d.m * (d.m + 1) // 2 * 2 + (d.m * (d.m + 1) // 2 if feedthrough else 0)
        if 2 * n_eff * d.m * d.m < 2 * unknowns + 4 * n:
            raise TooFewPointsError(f"argument 'frd': {n_eff} weighted point(s) are too few "
                                    f"for {n} mode(s)")

    trace: list[tuple[int, float]] = []
    if n_modes is not None:
        check_points(int(n_modes))
        best, bpoles = _fit_order(st, int(n_modes))
        trace.append((int(n_modes), best.rms))
        if progress is not None:
            progress(int(n_modes), best.rms)
        rule = f"n_modes={int(n_modes)} given"
    else:
        n = max(1, min(int(pk.size), MAX_START))
        while n > 1:
            try:
                check_points(n)
                break
            except TooFewPointsError:
                n -= 1
        check_points(n)
        best, bpoles = _fit_order(st, n)
        trace.append((n, best.rms))
        if progress is not None:
            progress(n, best.rms)
        n_start = n
        while best.rms > 2 * sig and n < min(n_start + MAX_EXTRA_MODES, MAX_MODES):
            try:
                check_points(n + 1)
            except TooFewPointsError:
                break
            nxt, npoles = _fit_order(st, n + 1)
            trace.append((n + 1, nxt.rms))
            if progress is not None:
                progress(n + 1, nxt.rms)
            if nxt.rms > 0.8 * best.rms:
                break
            best, bpoles, n = nxt, npoles, n + 1
        rule = (f"order rule: start at {n_start} (resonance peaks, at most {MAX_START}, "
                f"and what the points allow), add a mode "
                f"while the weighted RMS error > 2 x noise ({2 * sig:.3g}) and it drops by "
                f">= 20 %")
    if not best.modes and not best.lags:
        raise ParameterError("argument 'frd': the NI fit has no term with a positive gain "
                             "(is the data NI at all? see screen_frd)")
    name = f"ni-fit({d.name})" if d.name else "ni-fit"
    notes: list[str] = []
    cert = None
    for k, margin in enumerate(MARGINS):
        trial = best if k == 0 else _assemble(st, bpoles, best.iterations, margin)
        if not trial.modes and not trial.lags:
            continue
        plant = modal_plant(trial.modes, trial.lags, trial.D, name=name)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cert = certify(plant)
        if k:
            notes.append(f"margin {margin} (merge poles within, drop residue eigenvalues "
                         f"below, damping floor, lags allowed): checker {cert.status}")
        if str(cert.status) == "ni":
            best = trial
            break
    else:
        trial = best
        plant = modal_plant(best.modes, best.lags, best.D, name=name)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            cert = certify(plant)
    assert cert is not None
    fit = best
    rel = np.linalg.norm(modal_response(fit.modes, fit.lags, fit.D, d.omega) - d.G,
                         axis=(1, 2)) / nrm
    nviol = int(np.count_nonzero(~screen.consistent))
    what = ("weights 1 on points consistent with NI, 0 on the "
            f"{nviol} point(s) violated beyond noise" if weight is None
            else "user weights")
    msg = (f"{len(fit.modes)} mode(s), {len(fit.lags)} lag(s); {what}; relative-error least "
           f"squares; {rule}; checker: {cert.status}"
           + (f" (after stricter margins: {'; '.join(notes)})" if notes else ""))
    return NIFit(plant=plant, certificate=cert, modes=fit.modes, lags=fit.lags, D=fit.D,
                 error=_error(rel, screen.consistent), screen=screen, frd=d, weights=wband,
                 order_trace=tuple(trace), message=msg, vf_iterations=fit.iterations,
                 notes=tuple(notes))
