"""The frequency-domain test of Definition 1, with a witness anyone can re-check.

:func:`nicert.ni.definition.definition_test` decides the conditions of Definition 1 of the
paper for a minimal realization with the steps of this module, in this order, and stops at the
first one that fails:

1. ``D = D^T`` (witness kind ``"feedthrough"``): ``j(G - G^*) -> j(D - D^T)`` as
   ``omega -> oo``, which is indefinite unless ``D`` is symmetric;
2. poles (kind ``"pole"``): none at the origin or in ``Re s > 0``, imaginary-axis poles
   simple -- this is :func:`nicert.ni.poles.pole_witness`, reused as it stands;
3. ``G(0) = G(0)^T`` (kind ``"dc_gain"``): the limit ``omega -> 0`` of condition 2 of
   Definition 1;
4. the residue ``K0 = lim (s - j w0) j G(s)`` of every imaginary-axis pole ``j w0``
   (``w0 > 0``) is Hermitian and positive semidefinite (kind ``"residue"``); a simple pole
   that repeats the eigenvalue (a lossless mode with a residue of rank > 1; axis poles the
   error bounds do not tell apart) is one cluster, accepted only when it is proved
   semisimple -- each eigenvalue in its own exactly decoupled block of ``A`` -- and each
   block's residue is Hermitian PSD;
5. ``Phi(w) = j(G(jw) - G(jw)^*) >= 0`` for all ``w > 0`` except the imaginary-axis poles
   (kind ``"frequency"``).

Condition 5 is decided exactly, not on a grid: ``lambda_min(Phi)`` is continuous between
imaginary-axis poles and changes sign only where ``det Phi(w) = 0``, i.e. at the
imaginary-axis zeros ``s = j w`` of ``Psi(s) = G(s) - G(-s)^T``. These are finite generalized
eigenvalues of the system pencil of ``Psi`` (size ``2n + m``), computed once by the QZ
algorithm. The sorted candidates (pencil eigenvalues near the axis, pole frequencies and two
far probes) cut ``(0, oo)`` into intervals on which ``lambda_min(Phi)`` has one sign; one
evaluation at the geometric midpoint of each interval decides it. Every frequency response
costs ``O(n^2 m)`` through a complex Schur form, so the whole test costs ``O(n^3)``.

The crossings and float eigenvalues are floating-point searches, which in ill-conditioned
coordinates can miss a lightly damped resonance by many half-bandwidths. So every damped
resonance is also sampled from the pole screen's enclosure of the *given* data's pole
(:func:`nicert.ni.poles.resonance_samples`): at ``Im c +- s_lo * (0, 0.25, ..., 64)``, ``s_lo`` a
lower bound of its half-bandwidth, and over a uniform grid of step ``s_lo / 2`` where the
enclosure is wider than ``s_lo / 4``. Samples are merged only when they are equal floats. A
resonance whose enclosure reaches the axis, whose half-bandwidth is below 4 float spacings
(``j(G - G^*)`` may dip between two adjacent float frequencies) or that would need more than
:data:`nicert.ni.poles.WINDOW_SAMPLES_MAX` samples forbids the verdict "NI": the answer is
``inconclusive`` with that reason, unless a witness is proved.

A not-NI plant is refuted cheaply (issue 25): the modal response of all the sweep's
frequencies comes first (``O(n m^2)`` each, vectorized), and its most negative upper end, if
below twice the witness floor, is offered to :func:`nicert.check_witness` at once; proved, it
ends the test without the Schur form, its responses or the minimizer. Otherwise the sweep
reuses that modal response and goes on exactly as before, and in each negative interval the
sample itself (if below twice the floor) is checked before the minimizer refines it. These
only order the work: every witness is still the checker's, and the verdict "NI" still rests
on every sample above.

:func:`nicert.ni.definition.definition_test_many` runs the test on a stack of plants (of any
sizes). The common
member -- ``D = D^T``, every pole enclosed strictly in the left half plane, no DC-gain
witness, a regular pencil (:mod:`nicert.ni.frequency_stack`) -- takes the steps below as
array expressions over the members of its size: its samples as padded rows, the modal
responses of all members (set-up and values at every sample) together, the few samples the
modal response leaves to an LU response in one stacked LAPACK call, and the verdict "NI",
or a modal violation offered to the checker, read off the arrays; every other member, and
every member that needs more of the sweep (a search, ball arithmetic), runs its own steps
(conditions 1-4, its crossings by its own QZ, its samples) with the modal stage still
shared. A member's result is the one it gets alone, bit for bit;
:func:`nicert.ni.definition.definition_test` is the stack of one.

Everything is computed on the balanced and scaled plant of :meth:`nicert.Plant.scaled`
(``G~(s) = G(alpha s) / (beta gamma)``, which is NI exactly when ``G`` is) and reported in the
units of the given plant. A witness is returned only after :func:`nicert.check_witness` has
confirmed it on the given plant; residue and DC-gain witnesses are re-checked by
:func:`recheck_witness` with an independent computation.

Tolerances
----------
* A pole ``p`` is on the imaginary axis when ``|Re p| <= axis_rtol * |p|`` (default
  ``1e-9``): a mode with damping ratio ``zeta`` has ``|Re p| = zeta |p|``, so lightly damped
  modes (``zeta`` down to ``1e-8`` or so) are treated as damped, and their narrow resonance is
  part of condition 5. :func:`~nicert.ni.poles.pole_witness` uses the coarser
  ``1e-9 * max |p|`` for its screen; every pole on the axis by the rule above is also on the
  axis for it, so the simple-pole check covers every residue this module computes.
* A pencil eigenvalue ``s`` is a candidate crossing when ``|Re s| <= crossing_rtol * |s|``
  (default ``1e-2``, far above the ``O(eps cond)`` error of a computed simple zero); false
  candidates only cost an evaluation, and the imaginary parts of all other finite pencil
  eigenvalues are sampled as well.
* Violations count when they exceed ``Tolerances.witness`` relative to ``||G(jw)||_2``, the
  measure :func:`nicert.check_witness` uses, with a floor from rounding: where ``G(jw)`` is
  not resolved by floating point (a small difference of large terms near a transmission
  zero on the axis or a lossless pole, or an ill-conditioned ``jwI - A`` at low frequency),
  ``||G||`` is replaced by ``8 (n + m) eps r(w) / Tolerances.witness``, where
  ``r(w) = ||Y|| ||A|| ||X|| + ||C|| ||X|| + ||Y|| ||B|| + ||D||`` with
  ``X = (jwI - A)^{-1} B`` and ``Y = C (jwI - A)^{-1}`` bounds the first-order effect of the
  backward errors of the computation; rounding noise is never reported as a violation.
* A residue violation counts when ``-lambda_min((K0 + K0^*) / 2)`` exceeds
  ``Tolerances.witness`` times ``max(||K0||, w0 max(||G(0)||, ||D||))``
  (:func:`nicert.ni.check.residue_scale`: the residue of a mode of frequency ``w0`` and the
  plant's static gain) for a pole proved on the axis, else ``witness ||K0||``, or when
  ``||K0 - K0^*||`` exceeds ``witness ||K0||`` (see :func:`_residue_floors`: both are felt
  by ``j(G - G^*)`` next to the pole). The residue from the Schur form decides alone only
  where a second computation, from the plant's eigenvectors (``C v_i`` times row ``i`` of
  ``V^{-1} B``), agrees with it to half that floor and neither shows a violation;
  otherwise the checker's contour integral decides, with its first-order rounding bound
  (:func:`nicert.ni.check.residue_check`): a violation proved above the floor is a witness,
  one bounded below it is within tolerance, and anything between leaves the answer
  ``inconclusive``. A cluster is formed only by
  imaginary-axis poles that the pole screen's error bounds do not tell apart (a semisimple
  repeated pole, residue ``C P B``); a damped pole is never summed in.
* The DC gain counts as not symmetric when ``||G(0) - G(0)^T||`` exceeds both
  ``symmetry * ||G(0)||`` and the rounding bound ``64 n eps cond(A) ||C|| ||A^{-1} B||``
  (scaled coordinates).

References
----------
Definition 1 (negative imaginary systems) of Shi, Nikooienejad, Petersen, Moheimani, "A
negative imaginary approach to hybrid integrator-gain system control"; the NI lemma (Lemma 1)
is its state-space counterpart, decided elsewhere in :mod:`nicert`.
"""

from __future__ import annotations

import itertools
import math
import time
from collections.abc import Generator, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple, cast

import numpy as np
import scipy.linalg as sla
from numpy.typing import NDArray

from nicert.models.plant import Plant, Scaling
from nicert.ni.check import (
    Tolerances,
    Witness,
    check_witness,
    residue_check,
    residue_measures,
    residue_scale,
    residue_violation,
)
from nicert.ni.enclosures import (
    AdjointResponse,
    ModalEnclosure,
    components,
    eigen_residuals_stack,
    mirror_signs,
    norm2,
    norm2_stack,
    norm2_upper,
    phi_bounds,
)
from nicert.ni.poles import PoleScreen, pole_screen, pole_witness, resonance_samples

__all__ = ["DefinitionResult", "frequency_witness", "static_gain_scale"]

Array = NDArray[np.float64]
CArray = NDArray[np.complex128]

_EPS = float(np.finfo(float).eps)
_TINY = 1e-300
#: Rounding of a frequency response, in units of (n + m) eps r(w) (module docstring).
_NOISE = 8.0
#: Rounding of G(0), in units of n eps cond(A) ||C|| ||A^{-1} B||.
_DC_NOISE = 64.0
#: A pencil eigenvalue with |s| beyond this (scaled units, ||A~|| = 1) is infinite.
_S_MAX = 1e12
#: Both |alpha| and |beta| below this (relative) mark a singular pencil.
_SINGULAR = 1e-10
#: Above this many states the zeros of Psi(s) = G(s) - G(-s)^T come from one standard
#: eigenproblem of size 2n (:func:`_mobius_zeros`) instead of QZ of the (2n + m) pencil. Measured
#: here with one BLAS thread: QZ of the pencil costs 10x one eig(A) at n = 400 and 40x at
#: n = 800, the eigenvalues of a 2n matrix 2x and 3x.
_QZ_MAX_STATES = 100
#: Largest accepted condition number of Psi(s0) in that transform (its inverse enters the
#: transformed matrix); otherwise the next s0, and at last QZ.
_MOBIUS_COND = 1e6
#: Relative position error of the crossings that the transform may have at first order
#: (eps ||Z|| (s_max + s0)) when QZ's own first-order level (eps ||A|| / s_min) is smaller.
_MOBIUS_REL = 1e-8
#: Far probes below the smallest and above the largest candidate.
_PROBE = 1e3
#: Contour points of the residue re-check.
_CONTOUR_POINTS = 32
#: Fewest frequencies solved as one batch (fewer: one LAPACK triangular solve each), rows of
#: T per block of the batched substitution, and complex entries of X per batch. Measured
#: here with one BLAS thread (2026-12-21): the batch is 1.7-7x faster than one solve per
#: frequency from 32 frequencies at every n = 20..800, 5-11x at 200 frequencies; at 8 it is
#: 0.5-1.9x.
_BATCH_MIN = 16
_BLOCK = 32
_BATCH_ENTRIES = 1 << 20
#: Frequencies solved by one LU each before the Schur form is computed instead (its cost is
#: that of about 30 LU factorisations, measured here at n = 100..2000).
_LU_MAX = 24
#: Frequency-mode pairs per chunk of the modal response (:class:`_Modal`).
_MODAL_ENTRIES = 1 << 17
#: Frequency-mode pairs per matrix product of a chunk, at most (:func:`_modal_products`):
#: below OpenBLAS's threshold for threading a complex matrix-vector product (4096 entries).
#: A threaded product waits for the other core, milliseconds when that core is busy: on this
#: 2-core machine under load (2026-12-22) a stack of 200 NI plants at n = 20 (640 samples
#: each) spent 1.4 s in these products with the default threads, 0.14 s with one.
_MODAL_SERIAL = 4095
#: Frequency-mode pairs of one run of members in :func:`_modal_many` (1 MB of complex
#: reciprocals: a run's temporaries are reused memory, in cache). At 16 MB each run's
#: temporaries were fresh pages: measured here (2026-12-22) on stacks of 100 NI plants,
#: _modal_many took 122-149 us per member at n = 10 and 306 at n = 20, at 1 MB 83-91 and
#: 225-237. A member's values do not depend on its run.
_MODAL_GROUP_ENTRIES = 1 << 16
#: Negative intervals refined by the minimizer before giving up on confirmation.
_MAX_REFINE = 5
#: A sample whose relative value (upper end, with its rounding bound) is below this many
#: witness floors is offered to the checker before its interval is refined: only a matter of
#: cost (the checker decides either way; a sample near the floor is refined first, since the
#: checker's floor uses an enclosure of ``||G(0)||`` that may exceed the sweep's float one).
_SAMPLE_FIRST = 2.0
#: Undecided frequencies re-evaluated in ball arithmetic before giving up, and the time they
#: may take together (seconds).
_MAX_BALL = 200
#: Cost models of the two enclosures of undecided frequencies (seconds), fitted to times
#: measured on this machine for n = 10 ... 500 (3x3 MIMO): the modal enclosure's set-up (all
#: eigenpairs refined in ball arithmetic) 3.6 ms at n = 10, 0.26 s at 100, 1.7 s at 200,
#: 17.6 s at 500, then 0.2 ... 3.2 ms per frequency; the adjoint-corrected one (an LU and
#: O(n^2 m) balls per frequency) 1.0 ms at n = 10, 10 ms at 100, 0.2 s at 500. The modal one
#: goes first when it is the cheaper for the number of points, and is built only while its
#: set-up fits in what is left of the budget.
_COST_N = 500


def _modal_setup_s(n: int) -> float:
    return 3e-3 + 17.6 * (n / _COST_N) ** 2.5


def _modal_point_s(n: int) -> float:
    return 2e-4 + 3.2e-3 * (n / _COST_N)


def _adjoint_point_s(n: int) -> float:
    return 1e-3 + 0.2 * (n / _COST_N) ** 2


#: Largest plant given the modal enclosure (its set-up alone is about 2/3 of the budget here).
_MODAL_ENCLOSURE_MAX = 500
_BALL_SECONDS = 30.0


@dataclass(frozen=True, eq=False)
class DefinitionResult:
    """Outcome of :func:`nicert.ni.definition.definition_test`.

    Attributes
    ----------
    is_ni : bool or None
        ``True``: every condition of Definition 1 holds within the tolerances. ``False``:
        ``witness`` shows a violation and has passed :func:`nicert.check_witness`. ``None``:
        no decision (``message`` says why, e.g. a violation that could not be confirmed).
    witness : Witness or None
        The confirmed witness when ``is_ni`` is False.
    crossings : ndarray, shape (k,)
        Candidate crossing frequencies in rad/s (pencil eigenvalues near the imaginary axis),
        sorted; empty when the frequency condition was not reached.
    min_eig : float
        Smallest relative eigenvalue ``lambda_min(j(G(jw) - G(jw)^*)) / ||G(jw)||_2`` over
        the tested frequencies (NaN when the frequency condition was not reached).
    omega_min : float
        Frequency in rad/s where ``min_eig`` was attained (NaN likewise).
    message : str
        A sentence for people: the verdict and the condition that decided it.
    n_evaluations : int
        Number of frequency responses ``G(jw)`` evaluated by the frequency condition.
    """

    is_ni: bool | None
    witness: Witness | None
    crossings: Array
    min_eig: float
    omega_min: float
    message: str
    n_evaluations: int


# --------------------------------------------------------------------- frequency response
class _Response:
    """``G(jw)`` through the complex Schur form ``A = Z T Z^*``: ``O(n^2 m)`` per frequency.

    The Schur form (2.3-2.8x one ``eig(A)`` at n = 100..2000, measured here) is computed at
    the first call that needs it: until then, up to :data:`_LU_MAX` frequencies in all are
    solved by one LU factorisation of ``jwI - A`` each (:func:`lu_responses`, 0.07-0.09x one
    ``eig(A)``), which is all the sweep needs when the modal response decides almost every
    frequency.
    """

    def __init__(self, plant: Plant) -> None:
        self.plant = plant
        self.n = plant.n_states
        self.m = plant.n_io
        self.D: Array = plant.D
        self.count = 0
        self._schur = False  # computed yet
        self._lu_count = 0
        self.d_norm = norm2(plant.D)

    def _schur_form(self) -> None:
        T, Z = sla.schur(self.plant.A, output="complex", check_finite=False)
        self.T: CArray = np.asarray(T)
        self.Bh: CArray = np.asarray(Z.conj().T @ self.plant.B)
        self.Ch: CArray = np.asarray(self.plant.C @ Z)
        self.c_norm = norm2(self.Ch)
        self.b_norm = norm2(self.Bh)
        # an upper bound of ||T||_2 (it scales a rounding bound) without an SVD of T, which
        # costs about one eig(A)
        self.t_norm = norm2_upper(self.T)
        self.ChH: CArray = np.asarray(self.Ch.conj().T)
        self._trtrs = sla.get_lapack_funcs("trtrs", (self.T,))
        self._schur = True

    def schur(self) -> None:
        """Compute the Schur form (``T``, ``Bh``, ``Ch``, ...) if it is not there yet."""
        if not self._schur:
            self._schur_form()

    @property
    def poles(self) -> CArray:
        """Eigenvalues of ``A`` (the diagonal of ``T``, in its order), shape (n,)."""
        self.schur()
        return np.asarray(np.diag(self.T))

    def __call__(self, omega: Array) -> tuple[CArray, Array]:
        """``G(j omega_i)``, shape (k, m, m), and its rounding bound, shape (k,).

        The bound is the first-order effect of the backward errors of the Schur form and of
        the triangular solve (``||dT|| <~ eps ||T||``) and of the products with ``B``, ``C``:
        ``||Y|| ||T|| ||X|| + ||C|| ||X|| + ||Y|| ||B|| + ||D||`` with
        ``X = (jwI - T)^{-1} B`` and ``Y = C (jwI - T)^{-1}`` (in units of
        ``_NOISE (n + m) eps``; :func:`lu_responses` states its own). Many frequencies are solved
        together by one substitution sweep over the rows of ``T`` (``n`` BLAS calls, no
        ``n x n`` copy per frequency); a few one by one with LAPACK.
        """
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        G = np.empty((w.size, self.m, self.m), dtype=complex)
        mag = np.empty(w.size)
        with np.errstate(all="ignore"):
            if not self._schur and self._lu_count + w.size <= _LU_MAX:
                self._lu_count += w.size
                p = self.plant
                G, mag = lu_responses(p.A, p.B, p.C, p.D, w, self.d_norm)
            else:
                self.schur()
                nx = np.empty(w.size)
                ny = np.empty(w.size)
                if w.size < _BATCH_MIN:
                    for i, wi in enumerate(w):
                        G[i], nx[i], ny[i] = self._one(float(wi))
                else:
                    chunk = max(_BATCH_MIN, _BATCH_ENTRIES // max(self.n * self.m, 1))
                    for j in range(0, w.size, chunk):
                        sl = slice(j, j + chunk)
                        G[sl], nx[sl], ny[sl] = self._batch(w[sl])
                mag = (ny * self.t_norm * nx + self.c_norm * nx + ny * self.b_norm
                       + self.d_norm)
        self.count += w.size
        return G, mag

    def _one(self, w: float) -> tuple[CArray, float, float]:
        M = -self.T
        idx = np.arange(self.n)
        M[idx, idx] += 1j * w
        X, info_x = self._trtrs(M, self.Bh)
        YH, info_y = self._trtrs(M, self.ChH, trans=2)
        if info_x != 0 or info_y != 0:  # exactly singular: a pole
            return np.full((self.m, self.m), np.nan + 0j), math.nan, math.nan
        return (np.asarray(self.Ch @ X + self.D), float(np.linalg.norm(X)),
                float(np.linalg.norm(YH)))

    def _batch(self, w: Array) -> tuple[CArray, Array, Array]:
        """``X = (jwI - T)^{-1} B`` and ``Y^* = (jwI - T)^{-*} C^*`` for all ``w`` at once.

        Blocked substitution: rows of ``T`` in blocks of ``_BLOCK``; the coupling to the
        solved rows is one matrix product per block, the recursion inside a block runs row by
        row (``X_i = (B_i + T_{i,i+1:} X_{i+1:}) / (jw - T_ii)``, and the transposed forward
        recursion for ``Y^*``).
        """
        n, m, k = self.n, self.m, w.size
        km = k * m
        T = self.T
        Tc = T.conj()
        jw = 1j * w
        X = np.empty((n, km), dtype=complex)
        Z = np.empty((n, km), dtype=complex)
        Bt = np.repeat(self.Bh[:, None, :], k, axis=1).reshape(n, km)
        Ct = np.repeat(self.ChH[:, None, :], k, axis=1).reshape(n, km)
        dx = np.repeat((jw[None, :] - np.diag(T)[:, None])[:, :, None], m, axis=2).reshape(n, km)
        for e in range(n, 0, -_BLOCK):  # back substitution, blocks [s, e)
            s = max(0, e - _BLOCK)
            rhs = Bt[s:e] + (T[s:e, e:] @ X[e:] if e < n else 0.0)
            for i in range(e - 1, s - 1, -1):
                acc = rhs[i - s] + (T[i, i + 1:e] @ X[i + 1:e] if i + 1 < e else 0.0)
                X[i] = acc / dx[i]
        dz = np.conj(dx)
        for s in range(0, n, _BLOCK):  # forward substitution, blocks [s, e)
            e = min(n, s + _BLOCK)
            rhs = Ct[s:e] + (Tc[:s, s:e].T @ Z[:s] if s > 0 else 0.0)
            for i in range(s, e):
                acc = rhs[i - s] + (Tc[s:i, i] @ Z[s:i] if i > s else 0.0)
                Z[i] = acc / dz[i]
        X3 = X.reshape(n, k, m)
        G = np.einsum("ai,ikb->kab", self.Ch, X3) + self.D[None]
        nx = np.sqrt(np.sum(np.abs(X3) ** 2, axis=(0, 2)))
        ny = np.sqrt(np.sum(np.abs(Z.reshape(n, k, m)) ** 2, axis=(0, 2)))
        return np.asarray(G), np.asarray(nx), np.asarray(ny)


def lu_responses(A: Array, B: Array, C: Array, D: Array, w: Array, d_norm: Array | float
                 ) -> tuple[CArray, Array]:
    """``G(j w_r)`` by an LU factorisation of ``M_r = j w_r I - A_r`` each, and its rounding bound.

    ``A`` (n, n) or (k, n, n), ``B``, ``C``, ``D`` likewise (one plant for all frequencies, or
    one per frequency), ``w`` (k,), ``d_norm`` ``||D||`` (scalar or (k,)). The LU solves of
    all frequencies are stacked LAPACK calls (``numpy.linalg.solve``: one ``gesv`` per
    matrix, in chunks of about :data:`_BATCH_ENTRIES` entries), so each frequency's values
    are those it gets alone; a frequency where ``M_r`` is exactly singular (a pole) gets NaN.

    A posteriori, from the residual ``r = B - M X~`` of the computed ``X~ = M^{-1} B``:
    ``X - X~ = M^{-1} r``, so ``G - G~ = C M^{-1} r + (rounding of C X~ + D)``, and to
    first order ``|G - G~| <= ||Y|| (||r~|| + gamma_{n+1} || |M||X~| + |B| ||)
    + gamma_n || |C||X~| || + eps ||D||`` with ``Y = C M^{-1}`` (solved too, from
    ``M^T Y^T = C^T``) and ``r~`` the residual computed in floating point (its own rounding
    is the ``gamma_{n+1}`` term). Returned in the units of ``_NOISE (n + m) eps`` of the
    Schur bound (:meth:`_Response.__call__`), so the caller scales both alike.
    """
    k = w.size
    n = A.shape[-1]
    m = B.shape[-1]
    A3, B3, C3, D3 = (np.broadcast_to(X, (k, *X.shape[-2:])) for X in (A, B, C, D))
    dn = np.broadcast_to(np.asarray(d_norm, dtype=float), (k,))
    G = np.full((k, m, m), np.nan + 0j)
    mag = np.full(k, np.nan)
    step = max(1, _BATCH_ENTRIES // max(n * n, 1))
    for s in range(0, k, step):
        sl = slice(s, min(s + step, k))
        G[sl], mag[sl] = _lu_chunk(A3[sl], B3[sl], C3[sl], D3[sl], w[sl], dn[sl])
    return G, mag


def _lu_chunk(A: Array, B: Array, C: Array, D: Array, w: Array, dn: Array
              ) -> tuple[CArray, Array]:
    """:func:`lu_responses` of one chunk of frequencies (stacked arrays)."""
    n, m = A.shape[-1], B.shape[-1]
    M = (1j * w)[:, None, None] * np.eye(n) - A
    Bc = B.astype(complex)
    Ct = np.swapaxes(C, 1, 2).astype(complex)
    try:
        X = np.linalg.solve(M, Bc)
        YH = np.linalg.solve(np.swapaxes(M, 1, 2), Ct)
        ok = np.ones(w.size, dtype=bool)
    except np.linalg.LinAlgError:  # a singular M: each alone (the same gesv), NaN for it
        X = np.full(Bc.shape, np.nan + 0j)
        YH = np.full(Ct.shape, np.nan + 0j)
        ok = np.zeros(w.size, dtype=bool)
        for i in range(w.size):
            try:
                X[i:i + 1] = np.linalg.solve(M[i:i + 1], Bc[i:i + 1])
                YH[i:i + 1] = np.linalg.solve(np.swapaxes(M[i:i + 1], 1, 2), Ct[i:i + 1])
                ok[i] = True
            except np.linalg.LinAlgError:
                pass
    r = Bc - M @ X
    aX = np.abs(X)
    g1 = (n + 1) * _EPS / (1 - (n + 1) * _EPS)
    g0 = n * _EPS / (1 - n * _EPS)
    fro = (1, 2)
    err = (np.linalg.norm(YH, axis=fro) * (np.linalg.norm(r, axis=fro) + g1 * np.linalg.norm(
        np.abs(M) @ aX + np.abs(B), axis=fro)) + g0 * np.linalg.norm(np.abs(C) @ aX, axis=fro)
        + _EPS * dn)
    # complex products: |fl(a b) - a b| <= sqrt(2) gamma_2 |a b|, a few eps more than the
    # real gamma's; the Schur bound's factor 2 margin covers them, here a factor 2 too
    mag = 2.0 * err / (_NOISE * (n + m) * _EPS)
    G = C @ X + D
    G[~ok] = np.nan
    mag[~ok] = np.nan
    return np.asarray(G), np.asarray(mag)


class _Modal:
    """``G(jw) = C V (jwI - Lambda)^{-1} V^{-1} B + D``: ``O(n m^2)`` per frequency, vectorized.

    A fast first pass of the sweep, with a first-order rounding bound; a frequency it does not
    prove ``lambda_min > 0`` at is re-evaluated through the Schur form. With the float
    eigenpairs taken as exact numbers, ``A V - V Lambda = R`` and ``G`` of the data differs
    from the modal sum by ``C^ (jw - Lambda)^{-1} V^{-1} R (jw - Lambda)^{-1} B^`` to first
    order (``C^ = C V``, ``B^ = V^{-1} B``). The bound adds that term (with ``||r_j||``, the
    columns of ``R``, bounded by :func:`nicert.ni.enclosures.eigen_residuals` at the level of
    the true residual, else ``||R~|| + gamma_{n+1} || |A||V| + |V||Lambda| ||``; as
    ``||C^ (jw - L)^{-1}|| ||V^{-1} R|| ||(jw - L)^{-1} B^||`` or mode by mode through
    ``|(V^{-1} R)_ij| <= ||w_i|| ||r_j||``, rows of ``V^{-1}`` and columns of ``R``,
    whichever is smaller at that frequency), the rounding of ``C^``
    (``gamma_n |C||V|``), of ``B^`` (``8 n eps cond(V) ||B^||``, backward-stable LU) and of
    the sum (``gamma_n sum_i |c_i||b_i| / |jw - lambda_i|``), times 2 for the second-order
    terms. ``ok`` is False when ``V`` is too ill-conditioned (an upper bound of ``cond(V)``
    above 1e8) to help.
    """

    # set by :func:`_setup_modals` (where ``ok``)
    lam: CArray
    Ch: CArray
    Bh: CArray
    D: Array
    W: CArray
    c_col: Array
    b_row: Array
    cw: Array
    r_col: Array
    rb: Array
    S2: Array  # (n, 2): ||c_i||^2, ||b_i||^2
    S1: Array  # (n, 3): ||c_i|| ||b_i||, cw_i, rb_i
    e_c: float
    e_r: float
    e_b: float
    g: float
    d_norm: float

    def __init__(self, plant: Plant, *, setup: bool = True) -> None:
        self.plant = plant
        self.count = 0
        self.ok = False
        self.n, self.m = plant.n_states, plant.n_io
        if setup:
            _setup_modals([self])

    def __call__(self, omega: Array) -> tuple[CArray, Array]:
        """``G(j omega_k)``, shape (k, m, m), and the rounding bound of each, shape (k,).

        :func:`_modal_many` on a stack of one.
        """
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        return _modal_many([self], [w])[0]


#: Complex entries of ``V`` and ``V^{-1}`` kept together by :func:`_setup_modals` (members
#: of a stack are set up in groups of at most this many entries: memory at n = 2000).
_SETUP_ENTRIES = 1 << 21


def _modal_setups(plants: Sequence[Plant]) -> list[_Modal]:
    """:class:`_Modal` of every plant of a stack (:func:`_setup_modals`)."""
    out = [_Modal(p, setup=False) for p in plants]
    _setup_modals(out)
    return out


def _setup_modals(modals: Sequence[_Modal]) -> None:
    """Set up the modal responses of a stack: one LU of ``V`` each, the rest as arrays.

    Per member, LAPACK's ``getrf`` / ``getrs`` / ``getri`` (``B^ = V^{-1} B`` and ``V^{-1}``
    from one LU) and the error-free residual bound
    :func:`nicert.ni.enclosures.eigen_residuals`; the norms, products and bounds of the
    class docstring for the members of one size at once, as stacked array expressions
    (reductions along each member's own axes), so each member's values are those it gets
    alone. A member whose eigenvectors or LU are not finite, or whose ``V`` is too
    ill-conditioned, keeps ``ok`` False.
    """
    groups: dict[tuple[int, int], list[_Modal]] = {}
    for mo in modals:
        groups.setdefault((mo.n, mo.m), []).append(mo)
    for (n, _m), ms in groups.items():
        step = max(1, _SETUP_ENTRIES // max(2 * n * n, 1))
        for j in range(0, len(ms), step):
            _setup_group(ms[j:j + step], n)


def _setup_group(ms: Sequence[_Modal], n: int) -> None:
    """:func:`_setup_modals` of members of one size ``(n, m)``."""
    keep: list[_Modal] = []
    parts: list[tuple[CArray, CArray, CArray, CArray]] = []  # lam, V, B^, V^{-1}
    getrf, getrs, getri, getri_lwork = sla.get_lapack_funcs(
        ("getrf", "getrs", "getri", "getri_lwork"), dtype=np.complex128)
    lwork = int(getri_lwork(n)[0].real)
    with np.errstate(all="ignore"):
        for mo in ms:
            lam, V = mo.plant.eigen()  # the plant's one eig (cached; the routes use it too)
            if not (np.isfinite(lam).all() and np.isfinite(V).all()):
                continue
            lu, piv, info = getrf(V)
            if info < 0:  # pragma: no cover - an illegal argument
                continue
            Bh, info = getrs(lu, piv, mo.plant.B.astype(complex))
            if info != 0:  # pragma: no cover - an illegal argument
                continue
            # V^{-1} from the same LU, in its place (getri: no identity, no copy)
            Vi, info = getri(lu, piv, lwork=lwork, overwrite_lu=1)
            if info != 0:
                continue
            keep.append(mo)
            parts.append((np.asarray(lam), np.asarray(V), np.asarray(Bh), np.asarray(Vi)))
        if not keep:
            return
        lam_s = np.array([q[0] for q in parts])
        V = np.array([q[1] for q in parts])
        Bh = np.array([q[2] for q in parts])
        Vi = np.array([q[3] for q in parts])
        del parts
        C = np.array([mo.plant.C for mo in keep])
        Ch = C @ V
        finite = (np.all(np.isfinite(Bh), axis=(1, 2)) & np.all(np.isfinite(Vi), axis=(1, 2))
                  & np.all(np.isfinite(Ch), axis=(1, 2)))
        # upper bounds of the 2-norms (no SVD, which costs 1.5x one eig(A) at n = 2000); the
        # computed inverse is within 8 n eps cond(V) ||V^{-1}|| of V^{-1} (first order)
        v_norm = _norm2_upper_stack(V)
        vi_est = _norm2_upper_stack(Vi)
        vi_rows = np.linalg.norm(Vi, axis=2)
        del Vi
        k_inv = 8 * n * _EPS * v_norm * vi_est
        good = finite & np.isfinite(k_inv) & (v_norm * vi_est <= 1e8) & (k_inv < 0.5)
        vi_norm = vi_est / (1.0 - k_inv)  # >= ||V^{-1}||_2
        cond = v_norm * vi_norm
        g = (n + 1) * _EPS / (1 - (n + 1) * _EPS)
        absV = np.abs(V)
        e_c = g * np.linalg.norm(np.abs(C) @ absV, axis=(1, 2))
        # ||r_j|| of each column of R = A V - V Lambda, at the level of the true residual
        # (an error-free split of the product, all members at once); else with the rounding
        # of a plain evaluation
        gi = np.flatnonzero(good)
        A_s = np.array([keep[k].plant.A for k in gi]).reshape(gi.size, n, n)
        if gi.size == len(keep):  # every member (no copies)
            r_col = eigen_residuals_stack(A_s, V, lam_s)
        else:
            r_col = np.full((len(keep), n), np.nan)
            r_col[gi] = eigen_residuals_stack(A_s, V[gi], lam_s[gi])
        for k in gi[~np.all(np.isfinite(r_col[gi]), axis=1)]:
            A = keep[k].plant.A
            R = A @ V[k] - V[k] * lam_s[k][None, :]
            r_col[k] = np.linalg.norm(R, axis=0) + g * np.linalg.norm(
                np.abs(A) @ absV[k] + absV[k] * np.abs(lam_s[k])[None, :], axis=0)
        del absV
        e_r = np.linalg.norm(r_col, axis=1) * vi_norm  # ||V^{-1} R||
        # ||w_i|| of each row of V^{-1} (the left eigenvectors), with the error of the computed
        # inverse: |(V^{-1} R)_ij| <= ||w_i|| ||r_j||
        w_row = vi_rows + (k_inv * vi_norm)[:, None]
        e_b = 8 * n * _EPS * cond * np.linalg.norm(Bh, axis=(1, 2))
        mm = Ch.shape[1] * Bh.shape[2]
        # W[i, a * m + b] = C^[a, i] B^[i, b]: the residue of mode i, flattened
        W = (np.swapaxes(Ch, 1, 2)[:, :, :, None] * Bh[:, :, None, :]).reshape(len(keep), n, mm)
        c_col = np.linalg.norm(Ch, axis=1)  # ||c_i||
        b_row = np.linalg.norm(Bh, axis=2)  # ||b_i||
        cw = c_col * w_row
        rb = r_col * b_row
        # the mode data the bound sums, weighted by a_i^2 and by a_i (a = |jw - L|^{-1})
        S2 = np.stack([c_col ** 2, b_row ** 2], axis=2)
        S1 = np.stack([c_col * b_row, cw, rb], axis=2)
        ok = good & np.all(np.isfinite(cw), axis=1) & np.all(np.isfinite(rb), axis=1)
        d_norm = np.linalg.norm(np.array([mo.plant.D for mo in keep]), axis=(1, 2))
    for k, mo in enumerate(keep):
        if not ok[k]:
            continue
        mo.lam, mo.Ch, mo.Bh, mo.D = lam_s[k], Ch[k], Bh[k], mo.plant.D
        mo.e_c, mo.e_r, mo.e_b, mo.g = float(e_c[k]), float(e_r[k]), float(e_b[k]), g
        mo.W, mo.c_col, mo.b_row = W[k], c_col[k], b_row[k]
        mo.cw, mo.r_col, mo.rb = cw[k], r_col[k], rb[k]
        mo.S2, mo.S1 = S2[k], S1[k]
        mo.d_norm = float(d_norm[k])
        mo.ok = True


def _norm2_upper_stack(M: CArray) -> Array:
    """``min(||M_k||_F, sqrt(||M_k||_1 ||M_k||_inf)) >= ||M_k||_2`` of each matrix, no SVD."""
    return np.asarray(np.minimum(np.linalg.norm(M, axis=(1, 2)), np.sqrt(
        np.linalg.norm(M, 1, axis=(1, 2)) * np.linalg.norm(M, np.inf, axis=(1, 2)))))


def _modal_many(fasts: Sequence[_Modal], omegas: Sequence[Array]
                ) -> list[tuple[CArray, Array]]:
    """:class:`_Modal` responses of a stack: ``G(j omega)`` and its bound for each member.

    The members (each with ``ok`` set) need not share a size. The elementwise parts
    (``(jw - lambda_i)^{-1}``, its moduli, the bound's combination) run on the frequencies of
    a run of members of one size ``(n, m)`` at once (runs of at most
    :data:`_MODAL_GROUP_ENTRIES` frequency-mode pairs); the sums over the modes are one matrix
    product per member and chunk of about :data:`_MODAL_ENTRIES` frequency-mode pairs (the
    ``(k, n)`` temporaries then stay in cache: 10x faster at n = 800, 12 000 frequencies,
    measured here), on the member's own rows only. So a member's values are those it gets
    alone, bit for bit, whatever the stack.
    """
    out: list[tuple[CArray, Array] | None] = [None] * len(fasts)
    groups: dict[tuple[int, int], list[int]] = {}
    for i, f in enumerate(fasts):
        groups.setdefault((f.n, f.m), []).append(i)
    for (n, m), members in groups.items():
        ws_all = [np.atleast_1d(np.asarray(omegas[i], dtype=float)) for i in members]
        # members in runs of at most _MODAL_GROUP_ENTRIES frequency-mode pairs (at least one
        # member each): the (k, n) temporaries of a run stay bounded however large the stack
        # is; a member's values do not depend on its run
        runs: list[list[int]] = []
        total = 0
        for j, w_j in enumerate(ws_all):
            entries = w_j.size * max(n, 1)
            if not runs or (runs[-1] and total + entries > _MODAL_GROUP_ENTRIES):
                runs.append([])
                total = 0
            runs[-1].append(j)
            total += entries
        for run in runs:
            _modal_run(fasts, [members[j] for j in run], [ws_all[j] for j in run], n, m, out)
    return [o for o in out if o is not None]


def _modal_run(fasts: Sequence[_Modal], idx: Sequence[int], ws: Sequence[Array], n: int,
               m: int, out: list[tuple[CArray, Array] | None]) -> None:
    """:func:`_modal_many` of the members ``idx`` of one size, frequencies ``ws``, into ``out``."""
    sizes = np.array([w.size for w in ws], dtype=np.intp)
    ends = np.cumsum(sizes)
    w = np.concatenate(ws) if ws else np.zeros(0)
    mem = np.repeat(np.arange(len(idx)), sizes)
    lam = np.array([fasts[i].lam for i in idx])
    G = np.empty((w.size, m * m), dtype=complex)
    sq = np.empty((w.size, 2))  # ||C^ (jw - L)^{-1}||_F^2, ||(jw - L)^{-1} B^||_F^2
    lin = np.empty((w.size, 3))  # the sums of |c_i||b_i|, ||c_i|| ||w_i||, ||r_i|| ||b_i||
    step = max(8, _MODAL_ENTRIES // max(n, 1))
    with np.errstate(all="ignore"):
        inv = 1.0 / (1j * w[:, None] - lam[mem])  # (k, n)
        ai = np.abs(inv)
        a2 = ai * ai
        for j, i in enumerate(idx):
            f = fasts[i]
            for sl in _modal_products(int(ends[j] - sizes[j]), int(ends[j]), step, n, m):
                # G_k = sum_i (C^_i B^_i) / (jw_k - lambda_i): one product over the modes
                G[sl] = inv[sl] @ f.W
                sq[sl] = a2[sl] @ f.S2
                lin[sl] = ai[sl] @ f.S1
        yc2, xb2 = sq[:, 0], sq[:, 1]
        s_abs, t_c, t_b = lin[:, 0], lin[:, 1], lin[:, 2]
        e_r, e_b, e_c, g, dn = (np.array([getattr(fasts[i], a) for i in idx])[mem]
                                for a in ("e_r", "e_b", "e_c", "g", "d_norm"))
        D = np.array([fasts[i].D for i in idx])
        G3 = G.reshape(w.size, m, m) + D[mem]
        yc = np.sqrt(yc2)  # ||C^ (jw - Lambda)^{-1}||_F
        xb = np.sqrt(xb2)  # ||(jw - Lambda)^{-1} B^||_F
        # the residual term two ways: ||C^ (jw - L)^{-1}|| ||V^{-1} R|| ||(jw - L)^{-1} B^||,
        # and mode by mode, sum_ij ||c_i|| a_i ||w_i|| ||r_j|| a_j ||b_j|| (a = |jw - L|^{-1})
        t_r = np.minimum(yc * e_r * xb, t_c * t_b)
        bound = 2.0 * (t_r + yc * e_b + e_c * xb + g * s_abs + g * dn)
        # the factor 2 covers the second-order terms of (K - E)^{-1}, K = jw - Lambda,
        # E = V^{-1} R, only while ||K^{-1}|| ||E|| <= 1/2: nearer a float eigenvalue (which
        # may be off by more than a half-bandwidth) this response proves nothing
        if n:
            bound[_row_max(ai) * e_r > 0.5] = np.inf
    for j, i in enumerate(idx):
        sl = slice(int(ends[j] - sizes[j]), int(ends[j]))
        fasts[i].count += int(sizes[j])
        out[i] = (np.asarray(G3[sl]), np.asarray(bound[sl]))


def _row_max(X: Array) -> Array:
    """``X.max(axis=1)`` of a 2-d array with at least one column: the same values (a maximum
    is exact, NaN propagates) from one ``maximum.reduceat`` over the rows, which numpy's
    reduction along short rows (one inner loop per row) takes two to four times longer
    for (measured here at 10 and 20 columns, 64 000 and 128 000 rows)."""
    k, n = X.shape
    if k == 0:
        return np.zeros(0)
    return np.asarray(np.maximum.reduceat(np.ascontiguousarray(X).ravel(),
                                          np.arange(0, k * n, n)))


def _modal_products(start: int, end: int, step: int, n: int, m: int) -> list[slice]:
    """The rows of each matrix product of :func:`_modal_run` for one member's rows
    ``start:end``: its chunks of ``step`` rows; for ``m = 1`` each cut into products of at
    most :data:`_MODAL_SERIAL` entries (``n`` per row) and at least 2 rows.

    A chunk of one row (numpy's vector product: another BLAS kernel) stays one product; any
    other product has at least 2 rows. The cuts are counted from the member's own first row,
    so a member's products, and its floats, are the same alone and in any stack. Whether a
    cut product gives each row the bits of the whole chunk's product depends on the BLAS
    kernel (on this machine's default kernel it does; under ``OPENBLAS_CORETYPE=Nehalem`` the
    real products of the bound differ in the last bits; the complex matrix-matrix product of
    ``m > 1`` differs on both, which is why its chunks are not cut). Soundness does not rest
    on it: the bound of the sum (``gamma_n sum_i |c_i||b_i| / |jw - lambda_i|``) holds in any
    order of summation (``tests/test_definition_stack.py`` checks that cut and whole products
    lie within each other's bounds).
    """
    rows = step if m > 1 else max(3, _MODAL_SERIAL // max(n, 1))
    if 0 < end - start <= min(rows, step):  # the common case: one product
        return [slice(start, end)]
    out: list[slice] = []
    for s in range(start, end, step):
        e = min(s + step, end)
        cuts = [*range(s, e, rows), e]
        if len(cuts) > 2 and cuts[-1] - cuts[-2] == 1:
            cuts[-2] -= 1  # no one-row product cut from a longer chunk
        out.extend(slice(a, b) for a, b in itertools.pairwise(cuts))
    return out


def static_gain_scale(plant: Plant) -> float:
    """``max(||G(0)||, ||D||)``: violations are judged relative to at least this gain.

    A strictly proper plant stored in floating point (after a change of coordinates, say) is
    usually not exactly NI at very high frequencies, where a rounding-level ``CB`` term
    dominates ``G(jw)``; measured against ``||G(jw)||`` alone that would be a "witness" of
    relative size ``1e-9`` at ``1e9`` rad/s. Measured against the static gain it is not.
    """
    dn = norm2(plant.D)
    try:
        g0 = norm2(plant.dc_gain())
    except ZeroDivisionError:
        g0 = 0.0
    return max(dn, g0) if math.isfinite(g0) else dn


def _phi_min(G: CArray) -> Array:
    """``lambda_min(j(G - G^*))`` for each matrix of ``G``, shape (k,).

    For ``1 x 1`` matrices that is ``-2 Im G`` (the same float ``eigvalsh`` gives: every step
    there is exact while ``|Im G| < 2^1020``, and ``+ 0.0`` gives its zero the same sign).
    """
    if G.shape[1] == 1 and np.all(np.abs(G.imag) < 2.0 ** 1020):
        return np.asarray(-2.0 * G[:, 0, 0].imag + 0.0)
    Phi = 1j * (G - np.conj(np.swapaxes(G, 1, 2)))
    Phi = 0.5 * (Phi + np.conj(np.swapaxes(Phi, 1, 2)))
    return np.asarray(np.linalg.eigvalsh(Phi)[:, 0])


#: What :func:`_modal_table` gives for each member: the modal ``G`` (k, m, m), the bound of
#: ``lambda_min(Phi)`` (k,), where that proves ``lambda_min(Phi) >= 0`` (k,), and the float
#: ``lambda_min(Phi)`` and ``||G||_2`` (k,; NaN where ``G`` or its bound is not finite).
ModalTable = tuple[CArray, Array, NDArray[np.bool_], Array, Array]


#: What the steps of one member's test ask of the stack: the modal response of this (scaled)
#: plant at these frequencies (sorted, distinct).
_Request = tuple[Plant, Array]
#: What the stack answers: the plant's modal response (:func:`_modal_setups`) and its table
#: at the frequencies (:func:`_modal_table`), or None where the modal response is not usable.
_Answer = tuple[_Modal, "ModalTable"] | None
#: One member's test (:func:`_test_steps`): its requests, what it receives, its result.
_Steps = Generator[_Request, _Answer, "DefinitionResult"]


def _modal_table(fasts: Sequence[_Modal], omegas: Sequence[Array]) -> list[ModalTable]:
    """The modal responses of a stack with the bound of ``lambda_min(Phi)`` at each frequency.

    For each member, :func:`_modal_many`'s ``G`` and the bound of ``lambda_min(Phi)``:
    ``|lambda_min(Phi + dPhi) - lambda_min(Phi)| <= ||dPhi|| <= 2 ||dG||`` (Weyl), plus the
    rounding of ``Phi`` and of its eigenvalues; and where ``lambda_min(Phi)`` minus that
    bound is at least 0. Elementwise over all members' frequencies (of one ``m``),
    ``lambda_min`` by one stacked ``eigvalsh`` (one LAPACK call per matrix), so a member's
    values are those it gets alone. Raises ``numpy.linalg.LinAlgError`` if ``eigvalsh`` does
    (the caller then evaluates each member alone).
    """
    resp = _modal_many(fasts, omegas)
    out: list[ModalTable | None] = [None] * len(fasts)
    by_m: dict[int, list[int]] = {}
    for i, f in enumerate(fasts):
        by_m.setdefault(f.m, []).append(i)
    for idx in by_m.values():
        sizes = [resp[i][0].shape[0] for i in idx]
        G = np.concatenate([resp[i][0] for i in idx])
        raw = np.concatenate([resp[i][1] for i in idx])
        m = G.shape[1]
        good = np.all(np.isfinite(G), axis=(1, 2)) & np.isfinite(raw)
        bound = 2.0 * raw + 8 * (m + 2) * _EPS * np.linalg.norm(G, axis=(1, 2))
        phi = np.full(G.shape[0], np.nan)
        gn = np.full(G.shape[0], np.nan)
        if np.any(good):
            phi[good] = _phi_min(G[good])
            gn[good] = norm2_stack(G[good])
        lam = np.where(good, phi - bound, -np.inf)
        done = good & (lam >= 0)
        end = 0
        for i, k in zip(idx, sizes, strict=True):
            sl = slice(end, end + k)
            end += k
            out[i] = (G[sl], bound[sl], done[sl], phi[sl], gn[sl])
    return [t for t in out if t is not None]


def modal_proposal(w: Array, table: ModalTable, gain_floor: float, below: float
                   ) -> tuple[float, float] | None:
    """The most negative modal upper end at the sorted distinct ``w``, if below ``below``.

    ``table`` is the modal response at ``w`` (:func:`_modal_table`); the upper end is
    ``(lambda_min + bound) / max(||G||, gain_floor)`` where ``G`` and its bound are finite
    and the modal response does not prove ``lambda_min >= 0`` (there is no violation to
    propose where it does). Returns ``(omega, rel)`` at the first smallest, or None.
    """
    hi, good = modal_upper(table, gain_floor)
    return first_below(w, hi, good, below)


def modal_upper(table: ModalTable, gain_floor: Array | float) -> tuple[Array, NDArray[np.bool_]]:
    """The modal upper ends ``(lambda_min + bound) / max(||G||, gain_floor, tiny)`` of a table
    (elementwise; ``gain_floor`` per row or one), and where a violation may be proposed:
    ``G`` and its bound finite, ``lambda_min >= 0`` not proved."""
    G, bound, done, phi, gn = table
    good = np.all(np.isfinite(G), axis=(1, 2)) & np.isfinite(bound) & ~done
    with np.errstate(invalid="ignore"):
        hi = (phi + bound) / np.maximum(np.maximum(gn, gain_floor), _TINY)
    return hi, good


def first_below(w: Array, hi: Array, good: NDArray[np.bool_], below: float
                ) -> tuple[float, float] | None:
    """``(w, hi)`` at the first smallest ``hi`` where ``good``, if below ``below``."""
    if not np.any(good):
        return None
    hg = hi[good]
    k = int(np.argmin(hg))
    if not hg[k] < below:
        return None
    return float(w[good][k]), float(hg[k])


def early_result(plant: Plant, alpha: float, early: tuple[float, float], crossings: Array,
                 count: int, tol: Tolerances) -> DefinitionResult | None:
    """The verdict "not NI" from a modal proposal ``early`` (scaled units) if the checker
    proves its witness on ``plant``, else None (``count``: responses so far)."""
    w = _frequency_witness(plant, early[0] * alpha, early[1])
    if check_witness(plant, w, tol).passed:
        return _result(False, f"not NI: {w.detail}", witness=w, crossings=crossings,
                       min_eig=early[1], omega_min=early[0] * alpha, n_evaluations=count)
    return None


class _Sweep:
    """Relative ``lambda_min`` of ``Phi`` with its rounding bound, on the scaled plant.

    For each frequency, ``lam`` (computed), ``scale = max(||G(jw)||, gain_floor)`` and the
    first-order rounding bound ``rnd = 8 (n + m) eps r(w)`` of ``lam``. ``rel`` returns the
    upper end ``(lam + rnd) / scale``: below ``-witness`` the violation is real (up to first
    order). Frequencies where the lower end ``(lam - rnd) / scale`` is below ``-witness``
    while the upper end is not are *undecided* in floating point; they are kept for a
    re-evaluation in ball arithmetic.
    """

    def __init__(self, resp: _Response, witness_tol: float, gain_floor: float = 0.0,
                 fast: _Modal | None = None) -> None:
        self.resp = resp
        self.fast = fast if fast is not None and fast.ok else None
        self.noise = _NOISE * (resp.n + resp.m) * _EPS
        self.tol = witness_tol
        self.gain_floor = gain_floor
        self.best_rel = math.inf
        self.best_omega = math.nan
        self.undecided: list[tuple[float, float]] = []  # (lower end, omega)
        # the modal responses :meth:`modal_violation` computed (sorted by frequency), which
        # :meth:`rel` takes instead of evaluating them again
        self._cache: tuple[Array, CArray, Array, NDArray[np.bool_], Array, Array] | None = None
        # the frequencies :meth:`modal_violation` was asked about (a count the result reports)
        self._asked: list[Array] = []

    def _modal_cached(self, w: Array) -> tuple[ModalTable, bool]:
        """:meth:`_modal` at ``w``, taken from the cache where it was computed already, and
        whether all of it was there."""
        c = self._cache
        if c is None or c[0].size == 0:
            return self._modal(w), False
        cw = c[0]
        idx = np.minimum(np.searchsorted(cw, w), cw.size - 1)
        hit = cw[idx] == w
        if np.all(hit):
            return (c[1][idx], c[2][idx], c[3][idx], c[4][idx], c[5][idx]), True
        new = self._modal(w[~hit])
        parts = []
        for old, fresh in zip(c[1:], new, strict=True):
            arr = np.empty((w.size, *fresh.shape[1:]), dtype=fresh.dtype)
            arr[hit] = old[idx[hit]]
            arr[~hit] = fresh
            parts.append(arr)
        return (parts[0], parts[1], parts[2], parts[3], parts[4]), False

    @property
    def cached(self) -> int:
        """Number of frequencies :meth:`modal_violation` has judged."""
        return int(np.unique(np.concatenate(self._asked)).size) if self._asked else 0

    def modal_violation(self, omega: Array, below: float) -> tuple[float, float] | None:
        """The most negative modal upper end, if below ``below``: ``(omega, rel)``.

        The upper end ``(lambda_min + bound) / scale`` of the modal response (with its
        first-order bound), smallest over the frequencies where it is finite and does not
        prove ``lambda_min >= 0`` (``below`` is negative).
        Only a proposal: a witness from it counts once :func:`nicert.check_witness` has proved
        it. The modal responses are kept for :meth:`rel`.
        """
        if self.fast is None:
            return None
        w = np.unique(np.asarray(omega, dtype=float))
        if w.size == 0:
            return None
        table, all_cached = self._modal_cached(w)
        G, bound, done, phi, gn = table
        self._asked.append(w)
        if self._cache is None:
            self._cache = (w, *table)
        elif not all_cached:
            old = self._cache
            cw, order = np.unique(np.concatenate([old[0], w]), return_index=True)

            def merged(a: NDArray[Any], b: NDArray[Any]) -> NDArray[Any]:
                return np.concatenate([a, b])[order]

            self._cache = (cw, merged(old[1], G), merged(old[2], bound), merged(old[3], done),
                           merged(old[4], phi), merged(old[5], gn))
        return modal_proposal(w, (G, bound, done, phi, gn), self.gain_floor, below)

    def rel(self, omega: Array) -> Array:
        """Upper end of ``lambda_min(Phi(w)) / scale(w)``; NaN where ``G`` is not finite.

        With a fast modal response, frequencies where it proves ``lambda_min > 0`` (lower
        end of its bound at least 0) are decided by it; the others by the Schur form.
        """
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        if self.fast is None:
            return self._rel(w)
        (_, bound, done, phi, gn), _ = self._modal_cached(w)
        out = np.full(w.size, np.nan)
        self.resp.count += int(np.count_nonzero(done))
        if np.any(done):
            scale = np.maximum(np.maximum(gn[done], self.gain_floor), _TINY)
            out[done] = (phi[done] + bound[done]) / scale
            k = int(np.argmin(out[done]))
            if out[done][k] < self.best_rel:
                self.best_rel = float(out[done][k])
                self.best_omega = float(w[done][k])
        if not np.all(done):
            out[~done] = self._rel(w[~done])
        return out

    def _modal(self, w: Array) -> ModalTable:
        """The modal ``G``, the bound of ``lambda_min(Phi)``, where it proves ``>= 0``, the
        float ``lambda_min(Phi)`` and ``||G||_2`` (:func:`_modal_table`)."""
        assert self.fast is not None
        return _modal_table([self.fast], [w])[0]

    def attach(self, fast: _Modal, omega: Array, table: ModalTable) -> None:
        """Use the modal response ``fast`` (``ok``), whose ``table`` (:func:`_modal_table`) at
        the sorted ``omega`` the stack has computed."""
        self.fast = fast
        self._cache = (np.asarray(omega, dtype=float), *table)

    def _rel(self, w: Array) -> Array:
        G, mag = self.resp(w)
        out = np.full(G.shape[0], np.nan)
        good = np.all(np.isfinite(G), axis=(1, 2)) & np.isfinite(mag)
        if np.any(good):
            Gg = G[good]
            lam = _phi_min(Gg)
            gn = norm2_stack(Gg)
            scale = np.maximum(np.maximum(gn, self.gain_floor), _TINY)
            rnd = self.noise * mag[good]
            hi = (lam + rnd) / scale
            lo = (lam - rnd) / scale
            out[good] = hi
            wg = w[good]
            for j in np.flatnonzero((lo < -self.tol) & (hi >= -self.tol)):
                self.undecided.append((float(lo[j]), float(wg[j])))
        if np.any(np.isfinite(out)):
            k = int(np.nanargmin(out))
            if out[k] < self.best_rel:
                self.best_rel = float(out[k])
                self.best_omega = float(w[k])
        return out

    def scalar(self, u: float) -> float:
        """``rel`` at ``w = exp(u)`` (0 where not finite), for the minimizer."""
        v = float(self.rel(np.array([math.exp(u)]))[0])
        return v if math.isfinite(v) else 0.0


# ------------------------------------------------------------------------ pencils
def _pencil_eigs(p: Plant, shift: float = 0.0) -> tuple[CArray, bool]:
    """Finite zeros of ``Psi(s) - j shift I`` and whether the pencil looks singular.

    ``Psi(s) = G(s) - G(-s)^T`` has the realization ``A_Psi = blkdiag(A, -A^T)``,
    ``B_Psi = [B; C^T]``, ``C_Psi = [C, B^T]``, ``D_Psi = D - D^T``; its zeros are the
    finite eigenvalues of ``[[A_Psi, B_Psi], [C_Psi, D_Psi - j shift I]] - s blkdiag(I, 0)``.
    """
    A, B, C, D = p.A, p.B, p.C, p.D
    n, m = p.n_states, p.n_io
    k = 2 * n + m
    M = np.zeros((k, k), dtype=complex if shift else float)
    M[:n, :n] = A
    M[n:2 * n, n:2 * n] = -A.T
    M[:n, 2 * n:] = B
    M[n:2 * n, 2 * n:] = C.T
    M[2 * n:, :n] = C
    M[2 * n:, n:2 * n] = B.T
    M[2 * n:, 2 * n:] = (D - D.T) - 1j * shift * np.eye(m) if shift else D - D.T
    alpha, beta = _ggev(M, _pencil_mass(n, k))
    # ||M||_1 as numpy.linalg.norm(M, 1) computes it (the same sums), without its overhead
    scale = max(float(np.abs(M).sum(axis=0).max()), 1.0)
    a_abs, b_abs = np.abs(alpha), np.abs(beta)
    both_tiny = (a_abs <= _SINGULAR * scale) & (b_abs <= _SINGULAR)
    finite = (b_abs * _S_MAX > a_abs) & ~both_tiny
    return np.asarray(alpha[finite] / beta[finite]), bool(both_tiny.any())


#: ``blkdiag(I_2n, 0)`` of each pencil order (never written: ``ggev`` works on a copy), kept
#: up to order :data:`_MASS_MAX` (a lossless plant's QZ at n = 2000 would keep 128 MB).
_MASS: dict[tuple[int, int], Array] = {}
_MASS_MAX = 256


def _pencil_mass(n: int, k: int) -> Array:
    """The right-hand matrix ``blkdiag(I_2n, 0)`` of :func:`_pencil_eigs`, order ``k``."""
    N = _MASS.get((n, k))
    if N is None:
        N = np.zeros((k, k))
        N[:2 * n, :2 * n] = np.eye(2 * n)
        N.setflags(write=False)
        if k <= _MASS_MAX:
            _MASS[(n, k)] = N
    return N


#: LAPACK ``ggev`` and its workspace size for each (type, order) (queried once).
_GGEV: dict[tuple[str, int], tuple[Any, int]] = {}


def _ggev(M: Array | CArray, N: Array) -> tuple[CArray, CArray]:
    """``scipy.linalg.eig(M, N, right=False, homogeneous_eigvals=True)``: ``(alpha, beta)``.

    The same LAPACK call with the same workspace (so the same floats), without the wrapper's
    validation and workspace query per call (a quarter of its cost at order 21). Raises
    ``LinAlgError`` / ``ValueError`` as it does.
    """
    k = M.shape[0]
    key = (np.result_type(M, N).char, k)
    if key not in _GGEV:
        ggev, = sla.get_lapack_funcs(("ggev",), (M, N))
        _GGEV[key] = (ggev, int(ggev(M, N, lwork=-1)[-2][0].real))
    ggev, lwork = _GGEV[key]
    if ggev.typecode in "cz":
        alpha, beta, _vl, _vr, _work, info = ggev(M, N, 0, 0, lwork, 0, 0)
    else:
        alphar, alphai, beta, _vl, _vr, _work, info = ggev(M, N, 0, 0, lwork, 0, 0)
        alpha = alphar + 1j * alphai
    driver = "generalized eig algorithm (ggev)"
    if info < 0:
        raise ValueError(f"illegal value in argument {-info} of internal {driver}")
    if info > 0:
        raise np.linalg.LinAlgError(f"{driver} did not converge (LAPACK info={info})")
    return np.asarray(alpha, dtype=complex), np.asarray(beta, dtype=complex)


class _Setup(NamedTuple):
    s_min: float
    s_max: float
    allowed: float
    shifts: tuple[float, ...]


def _transform_setup(A: Array, poles: CArray) -> _Setup | None:
    """``s_min``, ``s_max`` (pole magnitudes), the accepted crossing error and the shifts.

    The eigensolver's backward error ``eps ||Z||`` moves a crossing ``s`` by about
    ``eps ||Z|| |s - s0|^2`` (first order, ``z = 1/(s - s0)``); QZ of the pencil moves it by
    ``eps ||A_Psi||`` (``||A|| ~ 1``), relative ``eps / s_min``: a transform is accepted up to
    :data:`_MOBIUS_REL` or that level. The shifts ``s0`` are tried in order around the
    geometric mean of the pole magnitudes. None when every pole is at the origin.
    """
    mags = np.abs(poles)
    mags = mags[mags > 0]
    if mags.size == 0:
        return None
    s_min, s_max = float(mags.min()), float(mags.max())
    allowed = max(_MOBIUS_REL, _EPS * max(float(np.linalg.norm(A, 1)), 1.0) / s_min)
    mid = math.sqrt(s_min * s_max)
    return _Setup(s_min, s_max, allowed, (mid, 3.0 * mid, mid / 3.0, 10.0 * mid, mid / 10.0))


def _mobius_zeros(p: Plant, poles: CArray) -> CArray | None:
    """Finite zeros of ``Psi(s) = G(s) - G(-s)^T`` from one standard eigenproblem of size 2n.

    For a real ``s0 > 0`` with ``s0 I - A`` and ``s0 I + A`` invertible, ``s = s0 + 1/z``
    maps ``Psi`` (realization ``A_Psi = blkdiag(A, -A^T)``, ``B_Psi = [B; C^T]``,
    ``C_Psi = [C, B^T]``, ``D = D^T``) to
    ``Psi(s0) + Ct (zI - At)^{-1} Bt`` with ``At = (A_Psi - s0 I)^{-1}``, ``Bt = -At B_Psi``,
    ``Ct = C_Psi At``. When ``Psi(s0) = C X1 B + B^T X2 C^T`` (``X1 = (s0 I - A)^{-1}``,
    ``X2 = (s0 I + A^T)^{-1}``) is invertible, the zeros of ``Psi`` are ``s0 + 1/z`` for the
    eigenvalues ``z != 0`` of ``At - Bt Psi(s0)^{-1} Ct`` (``z = 0``: zeros at infinity).
    Like QZ of the pencil this is a floating-point search (the crossings it proposes are
    sample points; every evaluation is judged for the exact data).

    Parameters
    ----------
    p : Plant
        The balanced, normalised plant (``||A|| ~ 1``) with ``D = D^T``.
    poles : ndarray of complex
        Its eigenvalues (to place ``s0`` inside their range).

    Returns
    -------
    ndarray of complex or None
        The finite zeros; None when no ``s0`` tried passes the tests (:data:`_MOBIUS_COND`
        for ``Psi(s0)``, e.g. a singular pencil; :data:`_MOBIUS_REL` for the accuracy of the
        crossings): the caller then uses QZ.
    """
    su = _transform_setup(p.A, poles)
    if su is None:
        return None
    A, B, C = p.A, p.B, p.C
    n = A.shape[0]
    eye = np.eye(n)
    for s0 in su.shifts:
        try:
            X1 = sla.solve(s0 * eye - A, eye, check_finite=False)
            X2 = sla.solve(s0 * eye + A.T, eye, check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            continue
        Bt = np.vstack([X1 @ B, X2 @ C.T])
        Ct = np.hstack([C @ X1, B.T @ X2])
        P0 = C @ Bt[:n] + B.T @ Bt[n:]
        if not (np.all(np.isfinite(Bt)) and np.all(np.isfinite(Ct)) and np.all(np.isfinite(P0))
                ) or np.linalg.cond(P0) > _MOBIUS_COND:
            continue
        Z = Bt @ np.linalg.solve(P0, Ct)
        Z[:n, :n] -= X1
        Z[n:, n:] -= X2
        znorm = float(np.linalg.norm(Z, 1))
        # relative eps ||Z|| (s_max + s0) at worst
        if not math.isfinite(znorm) or _EPS * znorm * (su.s_max + s0) > su.allowed:
            continue
        z = sla.eigvals(Z, overwrite_a=True, check_finite=False)
        z = z[np.abs(z) * _S_MAX > 1.0]  # |s - s0| < S_MAX: finite zeros
        return np.asarray(s0 + 1.0 / z)
    return None


def _square_zeros(p: Plant, poles: CArray) -> CArray | None:
    """Finite zeros of ``Psi(s) = G(s) - G(-s)`` (SISO) from one eigenproblem of size n.

    For a SISO plant ``G(-s)^T = G(-s)`` and ``(sI - A)^{-1} + (sI + A)^{-1} =
    2s (s^2 I - A^2)^{-1}``, so ``Psi(s) = 2s H(s^2)`` with ``H(lam) = C (lam I - A^2)^{-1} B``
    (``D`` cancels): the zeros of ``Psi`` are ``s = 0`` and ``+-sqrt(lam)`` for the zeros
    ``lam`` of ``H``, an ``n``-state system. They come from the transform of
    :func:`_mobius_zeros` applied to ``H`` at a real ``lam0 = s0^2 > 0``:
    ``X = (lam0 I - A^2)^{-1} = (s0 I + A)^{-1} (s0 I - A)^{-1}`` (two LU solves, ``A^2`` is
    not formed), ``H(lam0) = C X B`` and the zeros are ``lam0 + 1/z`` for the eigenvalues
    ``z != 0`` of ``X B H(lam0)^{-1} C X - X``. Half the order of the transform of ``Psi``
    itself: about an eighth of its cost.

    The eigensolver's backward error ``eps ||Z||`` moves ``lam`` by about
    ``eps ||Z|| |lam - lam0|^2`` (first order), so ``s = sqrt(lam)`` by the relative
    ``eps ||Z|| |lam - lam0|^2 / (2 |lam|)``; over ``s_min <= |s| <= s_max`` that is largest at
    an end (convex in ``|lam|``). The zeros are accepted when it is within the level the
    order-``2n`` transform is allowed (:data:`_MOBIUS_REL`, or QZ's ``eps ||A|| / s_min``)
    and the sum ``C X B`` has a condition ``sum |c_i| |(X B)_i| / |H(lam0)|`` of at most
    :data:`_MOBIUS_COND` (the bound on ``cond(Psi(s0))`` there). As there, the crossings
    are sample points and every evaluation is judged for the exact data.

    Parameters
    ----------
    p : Plant
        The balanced, normalised SISO plant (``||A|| ~ 1``).
    poles : ndarray of complex
        Its eigenvalues (to place ``s0`` inside their range).

    Returns
    -------
    ndarray of complex or None
        The finite zeros ``sqrt(lam)`` (one of each pair ``+-s``, which give the same
        frequency ``|Im s|``), without ``s = 0``; None for a MIMO plant or when no ``s0``
        tried passes the tests (the caller then uses :func:`_mobius_zeros` or QZ).
    """
    if p.n_io != 1:
        return None
    su = _transform_setup(p.A, poles)
    if su is None:
        return None
    A, B, C = p.A, p.B, p.C
    eye = np.eye(A.shape[0])
    for s0 in su.shifts:
        lam0 = s0 * s0
        try:
            X = sla.solve(s0 * eye + A, sla.solve(s0 * eye - A, eye, check_finite=False),
                          check_finite=False)
        except (np.linalg.LinAlgError, ValueError):
            continue
        xb = X @ B
        cx = C @ X
        h0 = C @ xb
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(h0))):
            continue
        h = float(h0[0, 0])
        # the condition of the sum C X B (its rounding, amplified) bounded as cond(Psi(s0))
        # is for the transform of Psi
        if not abs(h) * _MOBIUS_COND >= float((np.abs(C) @ np.abs(xb))[0, 0]) > 0:
            continue
        Z = np.outer(xb[:, 0] / h, cx[0]) - X
        znorm = float(np.linalg.norm(Z, 1))
        worst = max((r + lam0) ** 2 / r for r in (su.s_min ** 2, su.s_max ** 2))
        if not math.isfinite(znorm) or 0.5 * _EPS * znorm * worst > su.allowed:
            continue
        z = sla.eigvals(Z, overwrite_a=True, check_finite=False)
        z = z[np.abs(z) * _S_MAX * _S_MAX > 1.0]  # |lam - lam0| < S_MAX^2: finite zeros
        s = np.sqrt((lam0 + 1.0 / z).astype(complex))
        return np.asarray(s[s != 0])
    return None


def _split_candidates(s: CArray, crossing_rtol: float) -> tuple[Array, Array]:
    """Candidate crossings ``|Im s|`` (near the axis) and other sample points."""
    s = s[np.abs(s.imag) > 0]
    near = np.abs(s.real) <= crossing_rtol * np.abs(s)
    return np.abs(s.imag[near]), np.abs(s.imag[~near])


def _merge(points: Array) -> Array:
    """Sorted distinct positive finite points.

    Only equal floats are merged: samples a few float spacings apart are what resolves a
    resonance of damping ratio ``1e-15`` (merging within a relative ``1e-13`` had collapsed
    every offset of such a resonance into one point).
    """
    # numpy.unique's own steps for a 1-d array (sort, keep the first of equal runs), without
    # its overhead: no NaN is left to merge
    x = np.sort(points[np.isfinite(points) & (points > 0)])
    keep = np.empty(x.shape, dtype=bool)
    keep[:1] = True
    np.not_equal(x[1:], x[:-1], out=keep[1:])
    return x[keep]


def _merge_rows(P: Array) -> tuple[Array, NDArray[np.intp]]:
    """:func:`_merge` of each row of ``P`` (NaN: no point), and the number of points of each.

    Row ``i`` of the result holds that row's sorted distinct positive finite points in its
    first ``count[i]`` places (the floats :func:`_merge` gives), NaN after them.
    """
    P = np.where((P > 0) & (P < np.inf), P, np.nan)
    P.sort(axis=1)  # NaN last
    if P.shape[1] > 1:
        dup = P[:, 1:] == P[:, :-1]
        if np.any(dup):
            P[:, 1:][dup] = np.nan  # equal floats: the first one stays
            P.sort(axis=1)
    count = np.count_nonzero(P == P, axis=1)  # not NaN
    return P[:, :int(count.max(initial=0))], count


def _sweep_points(raw: Array) -> tuple[Array, NDArray[np.intp]]:
    """The sweep's samples of each member from its raw points (rows of ``raw``, NaN-padded).

    The candidates are the distinct positive finite points (:func:`_merge_rows`; ``[1]``
    for a member without any) and two far probes, :data:`_PROBE` times below the smallest and
    above the largest; the samples are the candidates and the geometric midpoints of
    neighbouring ones, sorted (NaN after the first ``count[i]`` of row ``i``).

    A probe is below the smallest (above the largest) candidate unless it underflows to 0
    (overflows), and a midpoint ``fl(sqrt(fl(a b)))`` of ``a < b`` lies in ``[a, b]`` unless
    ``a b`` under- or overflows (``sqrt(fl(a^2)) = a``, and both operations are monotonic):
    so where the probes and midpoints are positive and finite the rows are merged and sorted
    by placing them (the floats the general merge and sort give); otherwise by
    :func:`_merge_rows` and a sort.
    """
    base, nb = _merge_rows(raw)
    k = raw.shape[0]
    if base.shape[1] == 0 or nb.min() == 0:  # pragma: no cover - every plant has a pole
        base = np.concatenate([base, np.full((k, 1), np.nan)], axis=1)
        base[nb == 0, 0] = 1.0
        nb = np.maximum(nb, 1)
    rows = np.arange(k)
    lo, hi = base[:, 0] / _PROBE, base[rows, nb - 1] * _PROBE
    if lo.min() > 0 and hi.max() < np.inf:
        cands = np.empty((k, base.shape[1] + 2))
        cands[:, 0] = lo
        cands[:, 1:-1] = base
        cands[:, -1] = np.nan
        cands[rows, nb + 1] = hi
        nc = nb + 2
    else:
        cands, nc = _merge_rows(np.concatenate([base, lo[:, None], hi[:, None]], axis=1))
    mids = np.sqrt(cands[:, :-1] * cands[:, 1:])  # NaN past the last candidate
    if not np.any((mids <= 0) | (mids == np.inf)):  # NaN compares False
        pts = np.empty((k, 2 * cands.shape[1] - 1))
        pts[:, 0::2] = cands
        pts[:, 1::2] = mids
        pts = pts[:, :int(2 * nc.max() - 1)]
    else:
        pts = np.sort(np.concatenate([cands, mids], axis=1), axis=1)
    return pts, nc + np.maximum(nc - 1, 0)


# ---------------------------------------------------------------------- DC gain
def _dc_asymmetry(p: Plant) -> tuple[float, float, float, float]:
    """``||G(0) - G(0)^T||``, the limit it must exceed, ``||G(0)||`` and ``||D||``.

    Computed on the scaled plant and returned in the units of ``p``. A SISO ``G(0)`` is
    symmetric: its limit is not needed and not computed (``cond(A)`` costs an SVD).
    """
    ps, sc = p.scaled()
    A, B, C, D = ps.A, ps.B, ps.C, ps.D
    n = ps.n_states
    X = np.linalg.solve(A, B)
    G0 = D - C @ X
    asym = norm2(G0 - G0.T)
    g0 = norm2(G0)
    noise = 0.0
    if ps.n_io > 1:
        noise = _DC_NOISE * n * _EPS * float(np.linalg.cond(A)) * float(
            np.linalg.norm(C, 2)) * norm2(X)
    k = sc.beta * sc.gamma
    return k * asym, k * noise, k * g0, k * norm2(D)


def _dc_limit(noise: float, g0: float, tol: Tolerances) -> float:
    return max(tol.witness * g0, noise, _TINY)


# ---------------------------------------------------------------------- residues
def _schur_residue(resp: _Response, k: int) -> CArray:
    """Residue of ``C (sI - A)^{-1} B`` at the simple eigenvalue ``T[k, k]`` (scaled plant).

    With ``v`` the right and ``y`` the left eigenvector of the triangular ``T``, normalized
    so that ``v_k = y_k = 1`` (then ``y^* v = 1``), the residue is ``C Z v y^* Z^* B``.
    """
    T = resp.T
    n = resp.n
    lam = T[k, k]
    v = np.zeros(n, dtype=complex)
    v[k] = 1.0
    if k > 0:
        v[:k] = sla.solve_triangular(T[:k, :k] - lam * np.eye(k), -T[:k, k],
                                     check_finite=False)
    y = np.zeros(n, dtype=complex)
    y[k] = 1.0
    if k < n - 1:
        T22 = T[k + 1:, k + 1:] - lam * np.eye(n - k - 1)
        y[k + 1:] = sla.solve_triangular(T22.conj().T, -T[k, k + 1:].conj(), lower=True,
                                         check_finite=False)
    return np.asarray(np.outer(resp.Ch @ v, y.conj() @ resp.Bh))


def _judge_blocks(given_A: Array, ps: Plant, screen: PoleScreen, alpha: float, center: complex,
                  err: float,
                  count: int, kscale: float, even: bool, omega0: float, g0: float,
                  tol: Tolerances) -> tuple[str | None, CArray | None]:
    """Judge a cluster of ``count`` axis poles block by block (reason None: every one holds).

    The pole screen's eigenvalues are those of the exactly decoupled blocks of ``A`` (in the
    states' order); the cluster must have one in each of ``count`` different blocks. In its
    block each is simple (the others there are told apart by the error bounds), and its
    residue, of the block's own realization, is judged as a lone pole's (the Schur residue
    with the eigenvector residue agreeing to half the floor). Returns the reason otherwise,
    and the sum of the blocks' residues when every one was computed.
    """
    scr = screen.poles / alpha
    members = np.flatnonzero(np.abs(scr - center) <= screen.err / alpha + err)
    where = f"the {count} imaginary-axis poles at j{omega0:.6g}"
    if members.size != count:
        return f"{where} are not matched by the pole screen's eigenvalues", None
    label = np.empty(ps.n_states, dtype=np.intp)
    blocks = components(given_A, np.zeros_like(given_A))  # the data's pattern, not the scaled
    for b, idx in enumerate(blocks):
        label[idx] = b
    if np.unique(label[members]).size != count:
        return (f"{where} are not proved semisimple (two of them in one coupled block, where "
                "a Jordan block or two distinct poles with their own residues cannot be told "
                "apart at working precision)"), None
    total = np.zeros((ps.n_io, ps.n_io), dtype=complex)
    reason: str | None = None
    for i in members:
        idx = blocks[label[i]]
        ix = np.ix_(idx, idx)
        sub = Plant(ps.A[ix], ps.B[idx], ps.C[:, idx], ps.D)
        resp = _Response(sub)
        p = resp.poles
        kk = int(np.argmin(np.abs(p - scr[i])))
        d = np.abs(p - p[kk])
        d[kk] = np.inf
        K = 1j * _schur_residue(resp, kk) * kscale
        K2 = _ModalResidues(sub, kscale).residue(p[kk], 0.5 * float(np.min(d)), 1)
        if even:
            K = K.real.astype(complex)
            K2 = None if K2 is None else K2.real.astype(complex)
        total += K
        floors = _residue_floors(K, omega0, g0, bool(screen.axis[i]), tol.witness, even)
        if K2 is None or norm2(K2 - K) > 0.5 * min(floors):
            reason = reason or f"the residue of one of {where} is not decided at working precision"
        elif _residue_exceeds(K, floors):
            reason = reason or (f"the residue of one of {where} (in its own block) is not "
                                "Hermitian PSD")
    return reason, total


def _pole_errors(poles: CArray, on_axis: NDArray[np.bool_], alpha: float,
                 screen: PoleScreen) -> Array:
    """Error bounds of the imaginary-axis poles (scaled units), ``inf`` for the others.

    The pole screen's bound of the nearest of its poles (the given plant's, divided by
    ``alpha``) plus the distance between the two computed values.
    """
    out = np.full(poles.size, np.inf)
    idx = np.flatnonzero(on_axis)
    if idx.size:
        P = screen.poles / alpha
        d = np.abs(poles[idx, None] - P[None, :])
        j = np.argmin(d, axis=1)
        out[idx] = screen.err[j] / alpha + d[np.arange(idx.size), j]
    return out


def _residue_floors(K: CArray, omega0: float, g0: float, proved: bool,
                    witness: float, even: bool = False) -> tuple[float, float]:
    """The floors of ``-lambda_min((K + K^*) / 2)`` and of ``||K - K^*||``.

    Near a pole ``p = -sigma + j w0`` with the residue ``K = H + j N`` (``H``, ``N``
    Hermitian) of ``j G``, ``j(G - G^*)`` at ``w0 + d`` is about
    ``2 (sigma H + d N) / (sigma^2 + d^2)`` while ``||G||`` is about
    ``||K|| / sqrt(sigma^2 + d^2)``: relative to the local gain, ``N`` counts next to every
    pole (``d ~ sigma``, or the first floating-point frequencies off an exact axis pole) and
    ``H`` next to one that might be damped by an amount too small to resolve. So the floor
    of ``||K - K^*||`` is ``witness ||K||`` always, and that of the negative part of ``H`` is
    ``witness`` times :func:`nicert.ni.check.residue_scale` (condition 3 alone) only for a pole
    *proved* exactly on the axis, else ``witness ||K||`` too. (Red-team passes had
    ``Re p = -1e-40`` with ``H = -4.5e-20`` certified, ``j(G - G^*)`` at ``Im p`` twice
    ``||G||`` below zero; and a purely anti-Hermitian residue of 1.25e-23, with
    ``j(G - G^*)`` at the float next to ``w0`` 113 times the floor below zero.)

    With an exact sign symmetry (``even``: ``G(-s) = G(s)``, so ``K`` is real and
    ``N = 0`` exactly) the second floor is ``inf``.
    """
    rel = witness * max(norm2(K), _TINY)
    return (witness * residue_scale(K, omega0, g0) if proved else rel), (
        math.inf if even else rel)


def _residue_exceeds(K: CArray, floors: tuple[float, float]) -> bool:
    nK, asym, lmin = residue_measures(K)
    return -lmin * nK > floors[0] or asym * nK > floors[1]


def _proved_on_axis(pole: complex, alpha: float, screen: PoleScreen) -> bool:
    """Whether the pole screen's nearest pole (of the given plant) is proved on the axis."""
    j = int(np.argmin(np.abs(screen.poles - pole * alpha)))
    return bool(screen.axis[j])


def _residue_witness(omega0: float, K: CArray, floor: float,
                     floor_asym: float | None = None) -> Witness | None:
    """A residue witness when ``K`` violates condition 3 by more than the floors."""
    nK, asym, lmin = residue_measures(K)
    if nK == 0.0:
        return None
    floor_asym = floor if floor_asym is None else floor_asym
    if -lmin * nK > floor:
        return Witness("residue", f"the residue K0 of the pole at j{omega0:.6g} has the "
                       f"eigenvalue {lmin * nK:.3g} < 0 (relative {lmin:.3g})",
                       omega=omega0, eigenvalue=lmin * nK)
    if asym * nK > floor_asym:
        return Witness("residue", f"the residue K0 of the pole at j{omega0:.6g} is not "
                       f"Hermitian (||K0 - K0^*|| / ||K0|| = {asym:.3g})",
                       omega=omega0, eigenvalue=asym * nK)
    return None


_RESIDUE_BAD = "residue K0 is not Hermitian PSD"


class _ModalResidues:
    """Residues from the plant's one ``eig`` (``C v_i`` times row ``i`` of ``V^{-1} B``).

    A second computation of a residue, by another algorithm than the Schur form's: where the
    two differ by more than half the floor, neither is trusted and the contour integral
    decides. Built on first use (``V^{-1} B`` by one LU of ``V``).
    """

    def __init__(self, ps: Plant, kscale: float) -> None:
        self.ps = ps
        self.kscale = kscale
        self._data: tuple[CArray, CArray, CArray] | None = None
        self._failed = False

    def _setup(self) -> tuple[CArray, CArray, CArray] | None:
        if self._data is None and not self._failed:
            lam, V = self.ps.eigen()
            try:
                with np.errstate(all="ignore"):
                    Bm = np.linalg.solve(V, self.ps.B.astype(complex))
            except np.linalg.LinAlgError:
                self._failed = True
                return None
            Cm = self.ps.C @ V
            if not (np.all(np.isfinite(Bm)) and np.all(np.isfinite(Cm))):
                self._failed = True
                return None
            self._data = (np.asarray(lam), np.asarray(Cm), np.asarray(Bm))
        return self._data

    def residue(self, center: complex, radius: float, count: int) -> CArray | None:
        """``K = j C P B`` (given units) for the ``count`` eigenvalues within ``radius``."""
        data = self._setup()
        if data is None:
            return None
        lam, Cm, Bm = data
        idx = np.flatnonzero(np.abs(lam - center) <= radius)
        if idx.size != count:
            return None
        return np.asarray(1j * (Cm[:, idx] @ Bm[idx, :]) * self.kscale)


def _radius_of(cluster: NDArray[np.bool_], dist: Array) -> float:
    """Half-way from the cluster to the nearest pole outside it (0 for a lone pole)."""
    inside = float(np.max(dist[cluster]))
    outside = dist[~cluster]
    return 0.5 * (inside + float(np.min(outside))) if outside.size else math.inf


# ---------------------------------------------------------------------- symmetry
def even_by_signs(plant: Plant) -> bool:
    """Whether an exact sign symmetry of a SISO realization gives ``G(-s) = G(s)``.

    With ``S = diag(s)``, ``s_i = +-1``, such that ``S A S = -A`` (:func:`mirror_signs`:
    zero diagonal, bipartite sparsity; the colouring may be flipped on each connected
    component), ``S B = B`` and ``C S = -C``: ``-sI - A = -S (sI - A) S``, so
    ``G(-s) - D = -C S (sI - A)^{-1} S B = G(s) - D`` as rational functions. For real data
    ``G(-jw) = conj(G(jw))``, so ``G(jw)`` is real and ``j(G(jw) - G(jw)^*) = 0`` at every
    ``w`` that is not a pole: condition 2 of Definition 1 holds with equality. Only zero
    patterns and signs are used, so the conclusion is exact for the floating-point data (an
    undamped mechanical model with collocated force input and position output, in physical
    coordinates, has this structure).

    Parameters
    ----------
    plant : Plant

    Returns
    -------
    bool
        False for MIMO plants (``G(jw)`` real does not make it symmetric) and whenever the
        structure is absent.
    """
    if plant.n_io != 1:
        return False
    sgn = mirror_signs(plant.A)
    if sgn is None:
        return False
    b = plant.B[:, 0] != 0
    c = plant.C[0] != 0
    for idx in components(plant.A, np.zeros_like(plant.A)):
        sb = set(sgn[idx][b[idx]].tolist())
        sc = set(sgn[idx][c[idx]].tolist())
        if len(sb) > 1 or len(sc) > 1 or (sb and sb == sc):
            return False
    return True


# ---------------------------------------------------------------------- the test
def _result(is_ni: bool | None, message: str, *, witness: Witness | None = None,
            crossings: Array | None = None, min_eig: float = math.nan,
            omega_min: float = math.nan, n_evaluations: int = 0) -> DefinitionResult:
    c = np.zeros(0) if crossings is None else np.asarray(crossings, dtype=float)
    c.setflags(write=False)
    return DefinitionResult(is_ni=is_ni, witness=witness, crossings=c, min_eig=float(min_eig),
                            omega_min=float(omega_min), message=message,
                            n_evaluations=int(n_evaluations))


def _frequency_witness(plant: Plant, omega: float, rel: float) -> Witness:
    """A frequency witness at ``omega`` (for :func:`nicert.check_witness` to judge).

    ``jwI - A`` can be singular in floating point at a frequency next to a lightly damped
    pole: the float value then says nothing, the witness is still proposed (the checker
    decides it for the exact data, or rejects it) and never raises.
    """
    try:
        with np.errstate(all="ignore"):
            G = plant.freqresp([omega])[0]
    except (np.linalg.LinAlgError, ValueError):
        G = np.full((plant.n_io, plant.n_io), math.nan + 0j)
    return frequency_witness(G, omega, rel)


def frequency_witness(G: CArray, omega: float, rel: float) -> Witness:
    """A frequency witness at ``omega`` from a float ``G(j omega)`` (its text and eigenvalue).

    Parameters
    ----------
    G : ndarray of complex, shape (m, m)
        The response at ``omega`` (NaN where it could not be computed).
    omega : float
        Rad/s.
    rel : float
        The relative eigenvalue the search found (for the text).

    Returns
    -------
    Witness
        Of kind ``"frequency"``, for :func:`nicert.check_witness` to judge.
    """
    try:
        lam = float(_phi_min(G[None])[0]) if np.all(np.isfinite(G)) else math.nan
    except (np.linalg.LinAlgError, ValueError):
        lam = math.nan
    if not lam < 0:
        # the float value is wrong in sign (ill-conditioned data); the checker decides on an
        # enclosure for the exact data, so the text states only that
        what = "j(G(jw) - G(jw)^*) has a negative eigenvalue (float value unreliable here)"
    elif G.shape == (1, 1):
        what = f"Im G(jw) = {G[0, 0].imag:.3g} > 0"
    else:
        what = f"j(G(jw) - G(jw)^*) has the eigenvalue {lam:.3g} < 0"
    return Witness("frequency", f"{what} at w = {omega:.9g} rad/s (relative {rel:.3g})",
                   omega=float(omega), eigenvalue=lam if math.isfinite(lam) else None)


def _axis_poles(poles: CArray, alpha: float, screen: PoleScreen, axis_rtol: float
                ) -> NDArray[np.bool_]:
    """Which computed poles (of the scaled plant) are treated as imaginary-axis poles.

    Those within ``axis_rtol |p|`` of the axis, except where the pole screen proves the pole
    strictly stable (its inclusion, of the given plant's poles ``alpha p``, lies in
    ``Re s < 0``): a mode with damping ratio ``1e-10`` is a damped mode, whose residue
    condition 3 does not constrain -- it is sampled by the sweep instead.
    """
    on_axis = np.abs(poles.real) <= axis_rtol * np.abs(poles)
    proved_stable = screen.poles.real + screen.err < 0
    for k in np.flatnonzero(on_axis):
        p = poles[k] * alpha
        j = int(np.argmin(np.abs(screen.poles - p)))
        if proved_stable[j] and abs(screen.poles[j] - p) <= screen.err[j] + axis_rtol * abs(p):
            on_axis[k] = False
    return on_axis


def _screen_axis(screen: PoleScreen, axis_poles: CArray, alpha: float, axis_rtol: float
                 ) -> NDArray[np.bool_]:
    """Which poles of the screen are judged as imaginary-axis poles (by their residues).

    Those within ``err + axis_rtol |p|`` of a computed pole (of the scaled plant, times
    ``alpha``) that :func:`_axis_poles` treats as an axis pole -- the match it uses itself.
    """
    out = np.zeros(screen.poles.size, dtype=bool)
    if axis_poles.size:
        d = np.abs(screen.poles[:, None] - alpha * axis_poles[None, :])
        out = np.any(d <= (screen.err + axis_rtol * np.abs(screen.poles))[:, None], axis=1)
    return out


def _adjoint_decides(adj: AdjointResponse | ModalEnclosure, w_s: float, sc: Scaling,
                     g0: float, tol: Tolerances) -> bool:
    """Whether an enclosure of the scaled plant proves ``lambda_min >= -floor`` at ``w_s``.

    ``adj`` (:class:`nicert.ni.enclosures.AdjointResponse` or
    :class:`~nicert.ni.enclosures.ModalEnclosure`) is built on the scaled plant
    (``G_s(w_s) = G(alpha w_s) / (beta gamma)``), the floor is
    ``witness * max(||G(jw)||, g0)`` in the plant's units.
    """
    enc = adj.phi_bounds(w_s)
    if enc is None:
        return False
    low, _high, gn = enc
    k = sc.beta * sc.gamma
    return bool(low * k >= -tol.witness * max(gn * k, g0))


#: Numerical failures of one member (LAPACK, non-finite data), which end only its test.
_NUMERICAL = (np.linalg.LinAlgError, ValueError, ArithmeticError)


def _modal_stage(reqs: Sequence[_Request]) -> list[_Answer | BaseException]:
    """The stack's shared stage: modal responses set up and evaluated for all requests.

    A numerical failure of the stacked evaluation sends each member through it alone, so a
    failure is its member's (returned in its place, to be thrown into its steps).
    """
    fasts = _modal_setups([p for p, _ in reqs])
    ok = [k for k, f in enumerate(fasts) if f.ok]
    out: list[_Answer | BaseException] = [None] * len(reqs)
    try:
        tables: list[ModalTable | BaseException] = list(
            _modal_table([fasts[k] for k in ok], [reqs[k][1] for k in ok]))
    except _NUMERICAL:  # one member's failure: each alone, the failure its own
        tables = []
        for k in ok:
            try:
                tables.append(_modal_table([fasts[k]], [reqs[k][1]])[0])
            except _NUMERICAL as exc:
                tables.append(exc.with_traceback(None))
    for k, t in zip(ok, tables, strict=True):
        out[k] = t if isinstance(t, BaseException) else (fasts[k], t)
    return out


def _advance(steps: _Steps, value: _Answer | BaseException | None, start: bool = False
             ) -> _Request | DefinitionResult:
    """Run a member's steps on to their next request, or to their result.

    ``start``: the first step; else ``value`` is what the stack computed for the request (or
    the failure it raised, thrown into the steps).
    """
    try:
        if start:
            return next(steps)
        if isinstance(value, BaseException):
            return steps.throw(value)
        return steps.send(value)
    except StopIteration as stop:
        return cast(DefinitionResult, stop.value)
    except _NUMERICAL as exc:
        return numerical_failure(exc)


def numerical_failure(exc: BaseException) -> DefinitionResult:
    """The result of a member whose test raised a numerical failure ``exc``."""
    return _result(None, f"the Definition-1 test failed numerically ({type(exc).__name__}: "
                   f"{exc}): undecided")




def _test_steps(plant: Plant, tol: Tolerances, axis_rtol: float, crossing_rtol: float,
                first: float) -> _Steps:
    """The test of one member (see :func:`nicert.ni.definition.definition_test`), as a generator.

    It runs to the frequency sweep, then yields the one computation the members of a stack
    share -- the modal response at every sample of the sweep -- and receives it (or None:
    the sweep then evaluates it itself), and returns the result.
    """
    # 1. feedthrough (the limit w -> oo of condition 2): D must be exactly symmetric
    D = plant.D
    if not np.array_equal(D, D.T):
        dasym = float(np.max(np.abs(D - D.T)))
        w = Witness("feedthrough", "D is not symmetric, so j(G - G^*) -> j(D - D^T) is "
                    "indefinite at high frequency", eigenvalue=dasym)
        if check_witness(plant, w, tol).passed:
            return _result(False, f"not NI: D != D^T (max |D - D^T| = {dasym:.3g})", witness=w)
        return _result(None, f"D is not exactly symmetric (max |D - D^T| = {dasym:.3g}), but "
                       "the asymmetry is below the witness floor: symmetrize D if it should be "
                       "symmetric")

    # 2. poles (condition 1), each judged against its own error bound
    screen = pole_screen(plant)
    pw = pole_witness(plant, screen)
    pole_note = ""
    if pw is not None:
        if check_witness(plant, pw, tol).passed:
            return _result(False, f"not NI: {pw.detail}", witness=pw)
        # go on: a frequency witness would still settle it; "NI" cannot be concluded
        pole_note = (f"the pole screen found {pw.detail!r} but the independent proof failed: "
                     "the data do not decide it at working precision")

    ps, sc = plant.scaled()
    resp = _Response(ps)

    # 3. G(0) symmetric (the limit w -> 0 of condition 2)
    try:
        asym0, noise0, g0, _ = _dc_asymmetry(plant)
    except np.linalg.LinAlgError:
        return _result(None, "A is numerically singular although no pole at the origin was "
                       "found: G(0) is undefined")
    # the checker decides a proposed DC-gain witness in ball arithmetic for the exact data,
    # so it is proposed whenever the float asymmetry exceeds the floor, even below its
    # rounding bound; an unconfirmed proposal lets the test go on (and forbids "NI" only if
    # the asymmetry is not explained by rounding)
    if plant.n_io > 1 and asym0 > tol.witness * max(g0, _TINY):
        w = Witness("dc_gain", f"G(0) is not symmetric (||G(0) - G(0)^T|| = {asym0:.3g}, "
                    f"||G(0)|| = {g0:.3g})", eigenvalue=asym0)
        if check_witness(plant, w, tol).passed:
            return _result(False, f"not NI: {w.detail}", witness=w)
        if asym0 > _dc_limit(noise0, g0, tol):
            return _result(None, "G(0) looks asymmetric but the witness was not confirmed")

    # 4. residues of imaginary-axis poles (condition 3); with G(-s) = G(s) exactly (SISO),
    # the residue at jw is imaginary: K = jR is real, its imaginary part only rounding
    even = even_by_signs(plant)
    # the eigenvalues of the scaled plant's one eig (cached, the routes' too); the residues
    # need the Schur form, in whose order the poles are then taken
    # (a sign-symmetric realization has its poles on the axis: the Schur form at once)
    poles = resp.poles if even else np.asarray(ps.eigen()[0])
    if not np.all(np.isfinite(poles)):
        poles = resp.poles
    on_axis = _axis_poles(poles, sc.alpha, screen, axis_rtol)
    if np.any(on_axis):
        poles = resp.poles
        on_axis = _axis_poles(poles, sc.alpha, screen, axis_rtol)
    axis_idx = np.where(on_axis & (poles.imag > 0))[0]
    kscale = sc.alpha * sc.beta * sc.gamma
    n_contour = 0
    perr = _pole_errors(poles, on_axis, sc.alpha, screen)
    g0_orig = static_gain_scale(plant)
    modal = _ModalResidues(ps, kscale)
    done = np.zeros(poles.size, dtype=bool)
    residue_notes: list[str] = []

    def undecided_residue(cluster: NDArray[np.bool_], note: str) -> None:
        """No verdict "NI" with this residue; the sweep samples the poles as resonances."""
        residue_notes.append(note)
        on_axis[cluster] = False

    for k in axis_idx:
        if done[k]:
            continue
        # a cluster: the axis poles that the error bounds do not tell apart from this one (a
        # semisimple repeated pole), whose residue is the sum over the cluster -- never a
        # damped pole next to it, whose residue condition 3 does not constrain
        dist = np.abs(poles - poles[k])
        cluster = on_axis & (dist <= perr + perr[k])
        cluster[k] = True
        done |= cluster
        omega0 = float(poles[k].imag * sc.alpha)
        if np.count_nonzero(cluster) > 1:
            # Definition 1 allows a repeated axis pole only if it is semisimple, and its
            # residue is then the sum over the cluster; a Jordan block, or two distinct poles
            # the error bounds do not separate (each with its own residue, the sum PSD), must
            # not pass. Proved semisimple here when each eigenvalue of the cluster lies in its
            # own exactly decoupled block of A, where it is simple: then each block's residue
            # is judged (PSD residues sum to a PSD one, whether or not the poles coincide)
            note, Ksum = _judge_blocks(plant.A, ps, screen, sc.alpha, poles[k], perr[k],
                                       int(np.count_nonzero(cluster)), kscale, even, omega0,
                                       g0_orig, tol)
            if note is None:
                continue
            # the cluster's sum violating condition 3 means one of its poles does: a witness
            # if the checker's contour integral proves it
            cw = None if Ksum is None else _residue_witness(
                omega0, Ksum, *_residue_floors(Ksum, omega0, g0_orig, True, tol.witness))
            if cw is not None and check_witness(plant, cw, tol).passed:
                return _result(False, f"not NI: {cw.detail}", witness=cw)
            undecided_residue(cluster, note)
            continue
        R = _schur_residue(resp, int(k))
        K = 1j * R * kscale
        if even:
            K = K.real.astype(complex)
        # judged against max(||K||, w0 ||G(0)||) (residue_scale); the Schur residue decides
        # alone only when a second computation from the plant's eigenvectors agrees with it
        # to half the floor: otherwise (and for every apparent violation) the contour
        # integral of the checker, with its rounding bound, decides
        floors = _residue_floors(K, omega0, g0_orig, _proved_on_axis(poles[k], sc.alpha, screen),
                                 tol.witness, even)
        viol = residue_violation(K)
        K2 = modal.residue(poles[k], _radius_of(cluster, dist), int(np.count_nonzero(cluster)))
        agree = K2 is not None and norm2((K2.real.astype(complex) if even else K2) - K) <= (
            0.5 * min(floors))
        if not _residue_exceeds(K, floors) and agree:
            continue
        floor = floors[0]
        report, upper = residue_check(plant, omega0, tol)
        rw = _residue_witness(omega0, K, *floors)
        if report.passed and rw is not None and check_witness(plant, rw, tol).passed:
            return _result(False, f"not NI: {rw.detail}", witness=rw)
        if upper <= min(floors):  # the contour integral proves it within tolerance
            n_contour += 1
            continue
        fails = "; ".join(c.name for c in report.failures() if c.name != _RESIDUE_BAD)
        why = (f"its contour-integral re-check failed ({fails})" if fails else
               f"the contour integral bounds the violation by {upper:.3g} only")
        undecided_residue(cluster, f"the residue at j{omega0:.6g} is not decided at working "
                          f"precision (apparent violation {viol:.3g}, floor {floor:.3g}): {why}")
    if residue_notes:
        pole_note = "; ".join([pole_note, *residue_notes] if pole_note else residue_notes)
    axis_w = np.abs(poles.imag[on_axis])
    n_axis = int(np.count_nonzero(done))
    poles_note = (f"; {n_axis} imaginary-axis pole(s) w > 0, simple with Hermitian PSD residues"
                  if n_axis else "")
    if n_contour:
        poles_note += f" ({n_contour} of them decided by the contour integral)"

    # 5. j(G(jw) - G(jw)^*) >= 0 between the crossings (condition 2): identically 0 under an
    # exact sign symmetry; otherwise searched between the crossings
    if even:
        if pole_note:
            return _result(None, pole_note, min_eig=0.0, n_evaluations=resp.count)
        return _result(True, "NI: G(-s) = G(s) exactly by a sign symmetry of the realization "
                       "(S A S = -A, S B = B, C S = -C), so G(jw) is real and j(G - G^*) = 0 at "
                       f"every w that is not a pole{poles_note}", min_eig=0.0,
                       n_evaluations=resp.count)
    try:
        mob = None
        if ps.n_states > _QZ_MAX_STATES:
            mob = _square_zeros(ps, poles)
            mob = _mobius_zeros(ps, poles) if mob is None else mob
        s, singular = _pencil_eigs(ps) if mob is None else (mob, False)
        cross, extra = _split_candidates(s, crossing_rtol)
        if singular:
            resp.schur()
            gref = max(norm2(ps.D), resp.c_norm
                       * norm2(resp.Bh) / max(float(np.min(np.abs(poles))),
                                                                 _TINY))
            gref = min(gref, 1.0 / _EPS)
            for level in (1e-2, 1e-5, 1e-8):
                s_eps, _ = _pencil_eigs(ps, shift=level * gref)
                c2, e2 = _split_candidates(s_eps, crossing_rtol)
                cross = np.concatenate([cross, c2])
                extra = np.concatenate([extra, e2])
    except (np.linalg.LinAlgError, ValueError) as exc:
        return _result(None, f"the zeros of G(s) - G(-s)^T could not be computed: {exc}")
    cross = _merge(cross)
    pole_w = np.concatenate([np.abs(poles.imag), np.abs(poles)])
    # a violation hides best in a narrow band next to a lightly damped resonance: sample each
    # resonance at a few half-bandwidths too, so the search does not rest on the computed
    # crossings alone (which lose accuracy in ill-conditioned coordinates)
    # the float poles can be wrong by far more than a half-bandwidth (non-normal coordinates):
    # the samples that must resolve each damped resonance are placed from the enclosures of
    # the given data's poles, and a resonance they cannot cover forbids the verdict "NI"
    enc_pts, res_notes = resonance_samples(
        screen, sc.alpha, _screen_axis(screen, poles[on_axis], sc.alpha, axis_rtol) | screen.axis)
    if res_notes:
        pole_note = "; ".join([pole_note, *res_notes] if pole_note else res_notes)
    raw = np.concatenate([cross, extra, pole_w, enc_pts, np.abs(screen.poles) / sc.alpha,
                          np.abs(screen.poles.imag) / sc.alpha])
    pts_rows, n_pts = _sweep_points(raw[None])
    pts = pts_rows[0, :int(n_pts[0])]
    # do not evaluate at the imaginary-axis poles themselves
    skip = np.zeros(pts.size, dtype=bool)
    for w0 in _merge(axis_w):
        skip |= np.abs(pts - w0) <= 1e-13 * w0
    sweep = _Sweep(resp, tol.witness, static_gain_scale(ps))
    # a clear violation in the modal response (O(n m^2) per frequency, no Schur form) is
    # offered to the checker at once: proved, it ends the test without the rest of the sweep
    # (the Schur responses, the minimizer); not proved, the sweep below decides as always
    # -- first at the poles' frequencies (a few per mode, where a negative residue shows),
    # then at the rest
    wk = pts[~skip]
    at_poles = np.isin(wk, _merge(np.concatenate([pole_w, np.abs(screen.poles.imag) / sc.alpha])))
    # the stack's stage: the modal response (set up for all members together) at every sample
    w_all = np.unique(wk)
    got = yield ps, w_all
    if got is not None:
        sweep.attach(got[0], w_all, got[1])
    return _sweep_tail(_Tail(plant, ps, sc, resp, sweep, pts, skip, wk, at_poles, cross,
                             pole_note, poles_note, g0_orig), tol, first)


class _Tail(NamedTuple):
    """What the sweep of one member needs once its modal stage is answered."""

    plant: Plant
    ps: Plant
    sc: Scaling
    resp: _Response
    sweep: _Sweep
    pts: Array
    skip: NDArray[np.bool_]
    wk: Array
    at_poles: NDArray[np.bool_]
    cross: Array
    pole_note: str
    poles_note: str
    g0_orig: float


def _sweep_tail(t: _Tail, tol: Tolerances, first: float) -> DefinitionResult:
    """The sweep of condition 2 from its samples on (:func:`_test_steps`, and the members of
    :func:`nicert.ni.frequency_stack.fast_results` the array path does not decide)."""
    plant, ps, sc, resp, sweep = t.plant, t.ps, t.sc, t.resp, t.sweep
    pts, skip, wk, at_poles, cross = t.pts, t.skip, t.wk, t.at_poles, t.cross
    pole_note, poles_note, g0_orig = t.pole_note, t.poles_note, t.g0_orig
    cross_out = cross * sc.alpha
    for part in (wk[at_poles], wk[~at_poles]):
        early = sweep.modal_violation(part, -first * tol.witness)
        if early is not None:
            res = early_result(plant, sc.alpha, early, cross_out,
                               resp.count + int(sweep.cached), tol)
            if res is not None:
                return res
    rel = np.full(pts.size, np.nan)
    rel[~skip] = sweep.rel(pts[~skip])
    if not np.any(np.isfinite(rel)):
        return _result(None, "no frequency response could be evaluated", crossings=cross_out,
                       n_evaluations=resp.count)

    neg = np.where(np.isfinite(rel) & (rel < 0))[0]
    neg = neg[np.argsort(rel[neg])]
    tried: list[int] = []
    for k in neg:
        if len(tried) >= _MAX_REFINE:
            break
        if any(abs(int(k) - t) <= 1 for t in tried):
            continue
        tried.append(int(k))
        best_w, best_rel = float(pts[k]), float(rel[k])
        if best_rel < -first * tol.witness:
            # a clear violation at the sample itself: the checker is asked about it as it
            # stands, and the minimizer (about 50 responses) runs only if it is not proved
            w = _frequency_witness(plant, best_w * sc.alpha, best_rel)
            if check_witness(plant, w, tol).passed:
                return _result(False, f"not NI: {w.detail}", witness=w, crossings=cross_out,
                               min_eig=sweep.best_rel, omega_min=sweep.best_omega * sc.alpha,
                               n_evaluations=resp.count)
        lo = pts[k - 1] if k > 0 else pts[k]  # the end points are the far probes
        hi = pts[k + 1] if k + 1 < pts.size else pts[k]
        from scipy.optimize import minimize_scalar  # only here: keeps `import nicert` light

        opt = minimize_scalar(sweep.scalar, bounds=(math.log(lo), math.log(hi)),
                              method="bounded", options={"xatol": 1e-12, "maxiter": 200})
        if opt.success and float(opt.fun) < best_rel:
            best_w, best_rel = math.exp(float(opt.x)), float(opt.fun)
        w = _frequency_witness(plant, best_w * sc.alpha, best_rel)
        if check_witness(plant, w, tol).passed:
            return _result(False, f"not NI: {w.detail}", witness=w, crossings=cross_out,
                           min_eig=sweep.best_rel, omega_min=sweep.best_omega * sc.alpha,
                           n_evaluations=resp.count)
    min_eig, omega_min = sweep.best_rel, sweep.best_omega * sc.alpha
    # negative values above the floor are within tolerance, but only if every negative
    # interval was searched for its minimum and none went below the floor
    searched = all(any(abs(int(k) - t) <= 1 for t in tried) for k in neg)
    if neg.size and (sweep.best_rel < -tol.witness or not searched):
        return _result(None, f"j(G - G^*) is negative (relative {min_eig:.3g} at w = "
                       f"{omega_min:.6g} rad/s) but no witness passed the independent check",
                       crossings=cross_out, min_eig=min_eig, omega_min=omega_min,
                       n_evaluations=resp.count)
    # frequencies the floating-point sweep could not decide: re-evaluate in ball arithmetic
    undecided = sorted(set(sweep.undecided))
    t_ball = time.monotonic()

    def settle(points: list[tuple[float, float]], enc: AdjointResponse | ModalEnclosure
               ) -> list[tuple[float, float]]:
        """The points ``enc`` does not decide (all the rest once the budget is spent)."""
        kept: list[tuple[float, float]] = []
        for i, u in enumerate(points):
            if time.monotonic() - t_ball > _BALL_SECONDS:
                return kept + points[i:]
            if not _adjoint_decides(enc, u[1], sc, g0_orig, tol):
                kept.append(u)
        return kept

    n_s = ps.n_states
    modal_setup = _modal_setup_s(n_s)

    def modal_enclosure() -> ModalEnclosure | None:
        left = _BALL_SECONDS - (time.monotonic() - t_ball)
        if ps.n_states > _MODAL_ENCLOSURE_MAX or modal_setup > left:
            return None
        try:
            return ModalEnclosure(ps)
        except ValueError:
            return None

    # the enclosure from refined eigenpairs costs O(n^3) ball arithmetic once, then
    # O(n m^2) per frequency; the adjoint-corrected one an LU and O(n^2 m) balls per frequency
    # but it can fail where cond(j w I - A) u >= 1: the first goes first when it is cheaper
    # for this many points, and takes what the second leaves
    k_und = len(undecided)
    modal_first = modal_setup + k_und * _modal_point_s(n_s) < k_und * _adjoint_point_s(n_s)
    if modal_first:
        me = modal_enclosure()
        if me is not None:
            undecided = settle(undecided, me)
    if undecided:
        undecided = settle(undecided, AdjointResponse(ps))
    if undecided and not modal_first:
        me = modal_enclosure()
        if me is not None:
            undecided = settle(undecided, me)
    if undecided and time.monotonic() - t_ball > _BALL_SECONDS:
        return _result(None, f"{len(undecided)} frequencies where the rounding bound of G(jw) "
                       "exceeds the witness floor; their re-evaluation ran out of its "
                       f"{_BALL_SECONDS:g} s budget: undecided", crossings=cross_out,
                       min_eig=undecided[0][0], omega_min=undecided[0][1] * sc.alpha,
                       n_evaluations=resp.count)
    for lo_rel, w_s in undecided[:_MAX_BALL]:
        if time.monotonic() - t_ball > _BALL_SECONDS:
            return _result(None, f"{len(undecided)} frequencies where the rounding bound of "
                           "G(jw) exceeds the witness floor; the ball re-evaluation ran out of "
                           f"its {_BALL_SECONDS:g} s budget: undecided", crossings=cross_out,
                           min_eig=lo_rel, omega_min=w_s * sc.alpha, n_evaluations=resp.count)
        enc = phi_bounds(plant, w_s * sc.alpha)
        if enc is None:
            return _result(None, f"at w = {w_s * sc.alpha:.6g} rad/s the rounding bound of "
                           "G(jw) exceeds the witness floor and ball arithmetic is not "
                           "available: undecided at working precision", crossings=cross_out,
                           min_eig=lo_rel, omega_min=w_s * sc.alpha, n_evaluations=resp.count)
        low, _high, gn = enc
        if _high < -tol.witness * max(gn, g0_orig):
            w = _frequency_witness(plant, w_s * sc.alpha, _high / max(gn, g0_orig))
            if check_witness(plant, w, tol).passed:
                return _result(False, f"not NI: {w.detail}", witness=w, crossings=cross_out,
                               min_eig=_high / max(gn, g0_orig), omega_min=w_s * sc.alpha,
                               n_evaluations=resp.count)
        if low < -tol.witness * max(gn, g0_orig):
            return _result(None, f"at w = {w_s * sc.alpha:.6g} rad/s a violation above the "
                           "witness floor cannot be excluded (ball enclosure "
                           f"[{low:.3g}, {_high:.3g}]) nor confirmed", crossings=cross_out,
                           min_eig=low / max(gn, g0_orig), omega_min=w_s * sc.alpha,
                           n_evaluations=resp.count)
    if len(undecided) > _MAX_BALL:
        return _result(None, f"{len(undecided)} frequencies where the rounding bound of G(jw) "
                       "exceeds the witness floor: undecided at working precision",
                       crossings=cross_out, min_eig=min(u[0] for u in undecided),
                       omega_min=undecided[0][1] * sc.alpha, n_evaluations=resp.count)
    if pole_note:
        return _result(None, pole_note, crossings=cross_out, min_eig=sweep.best_rel,
                       omega_min=sweep.best_omega * sc.alpha, n_evaluations=resp.count)
    return ni_result(min_eig, omega_min, resp.count, cross.size, cross_out, poles_note)


def ni_result(min_eig: float, omega_min: float, count: int, n_cross: int, crossings: Array,
              poles_note: str = "") -> DefinitionResult:
    """The verdict "NI" of a finished sweep (``count`` responses, ``n_cross`` crossings)."""
    return _result(True, f"NI within tolerance: smallest relative eigenvalue of j(G - G^*) is "
                   f"{min_eig:.3g} at w = {omega_min:.6g} rad/s ({count} frequencies, "
                   f"{n_cross} candidate crossings){poles_note}", crossings=crossings,
                   min_eig=min_eig, omega_min=omega_min, n_evaluations=count)
