"""The :class:`Plant`: a validated, square, real LTI state-space model ``(A, B, C, D)``.

``G(s) = C (sI - A)^{-1} B + D`` with ``A`` of shape ``(n, n)``, ``B`` ``(n, m)``,
``C`` ``(m, n)`` and ``D`` ``(m, m)``. Construction validates shapes and finiteness and never
changes the data; conversions from python-control objects, transfer functions and files live
here as class methods.
"""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import scipy.linalg as sla
from numpy.typing import ArrayLike, NDArray

from nicert.errors import (
    DimensionError,
    EntryRangeError,
    NicertError,
    NonFiniteError,
    NotRealError,
    NotSquareError,
    PlantFileError,
)

__all__ = ["Plant", "Scaling", "balance", "fill_caches"]

Array = NDArray[Any]


#: Largest accepted magnitude of an entry: squares and sums of products of entries must stay
#: finite in float64 (max about 1.8e308), or balancing, norms and solves overflow and report
#: nonsense (e.g. "G(s) = D is constant").
MAX_ENTRY = 1e150


def _entry_kind_error(name: str, raw: Array) -> NotRealError | None:
    """Why the entries of ``raw`` are not real numbers, or ``None``."""
    kind = raw.dtype.kind
    if kind == "b":
        return NotRealError(f"argument {name!r}: entries are booleans, not real numbers")
    if kind in "USV":
        return NotRealError(f"argument {name!r}: entries are strings ({str(raw.flat[0])!r}, ...), "
                            "not real numbers")
    if kind == "O":
        for x in raw.flat:
            if isinstance(x, bool | np.bool_) or not isinstance(x, numbers.Number):
                return NotRealError(f"argument {name!r}: entry {x!r} of type "
                                    f"{type(x).__name__} is not a real number")
            if isinstance(x, complex | np.complexfloating) and x.imag != 0:
                return NotRealError(f"argument {name!r}: entry {x!r} is complex")
        return None
    if kind == "c" and np.any(np.imag(raw) != 0):
        return NotRealError(f"argument {name!r}: {int(np.count_nonzero(np.imag(raw)))} "
                            "entries are complex (the plant must be real)")
    if kind not in "iufc":
        return NotRealError(f"argument {name!r}: entries of type {raw.dtype} are not real numbers")
    return None


def _as_matrix(name: str, value: ArrayLike, *, ndim_hint: str) -> Array:
    """Convert ``value`` to a 2-D float64 array or raise a named error."""
    try:
        raw = np.asarray(value)
    except (TypeError, ValueError) as exc:
        raise DimensionError(
            f"argument {name!r}: cannot be read as a real matrix ({exc})") from None
    bad = _entry_kind_error(name, raw)
    if bad is not None:
        raise bad
    try:
        arr = np.array(np.real(raw) if raw.dtype.kind == "c" else raw, dtype=float)
    except (TypeError, ValueError, OverflowError) as exc:
        raise DimensionError(
            f"argument {name!r}: cannot be read as a real matrix ({exc})") from None
    if arr.ndim == 0:
        arr = arr.reshape(1, 1)
    elif arr.ndim == 1:
        arr = arr.reshape(1, -1) if ndim_hint == "row" else arr.reshape(-1, 1)
    if arr.ndim != 2:
        raise DimensionError(f"argument {name!r}: expected a 2-D matrix, got {arr.ndim} dimensions")
    if not np.all(np.isfinite(arr)):
        nbad = int(np.count_nonzero(~np.isfinite(arr)))
        raise NonFiniteError(f"argument {name!r}: {nbad} entries are NaN or infinite")
    big = float(np.max(np.abs(arr))) if arr.size else 0.0
    if big > MAX_ENTRY:
        raise EntryRangeError(
            f"argument {name!r}: an entry of magnitude {big:.3g} exceeds {MAX_ENTRY:g}; products "
            "of such entries overflow float64 (rescale the model's units)")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class Scaling:
    """A change of coordinates that maps a plant to a well-scaled one.

    The scaled plant is ``At = T^{-1} A T / alpha``, ``Bt = T^{-1} B / (alpha beta)``,
    ``Ct = C T / gamma``, ``Dt = D / (beta gamma)``, so ``Gt(s) = G(alpha s) / (beta gamma)``.
    A NI-lemma matrix ``Yt`` of the scaled plant maps back to
    ``Y = (beta / gamma) T Yt T^T`` (see :meth:`unscale_Y`); time scaling by ``alpha`` leaves
    ``Y`` unchanged.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Diagonal of the state scaling ``T``.
    alpha, beta, gamma : float
        Frequency, input and output scale factors (all positive).
    """

    t: Array
    alpha: float
    beta: float
    gamma: float

    def unscale_Y(self, Yt: Array) -> Array:
        """Map a lemma matrix of the scaled plant back to original coordinates."""
        Y = (self.beta / self.gamma) * (self.t[:, None] * Yt * self.t[None, :])
        return np.asarray(0.5 * (Y + Y.T))

    def scale_Y(self, Y: Array) -> Array:
        """Map a lemma matrix of the original plant to scaled coordinates."""
        Yt = (self.gamma / self.beta) * (Y / self.t[:, None] / self.t[None, :])
        return np.asarray(0.5 * (Yt + Yt.T))


@dataclass(frozen=True, eq=False)
class Plant:
    """A square real LTI plant ``G(s) = C (sI - A)^{-1} B + D``.

    Parameters
    ----------
    A : array_like, shape (n, n)
        State matrix.
    B : array_like, shape (n, m)
        Input matrix (a 1-D array is read as a column).
    C : array_like, shape (m, n)
        Output matrix (a 1-D array is read as a row).
    D : array_like, shape (m, m), optional
        Feedthrough; zero when omitted.
    name : str, optional
        A label carried into results.

    Raises
    ------
    DimensionError
        If the shapes do not fit together.
    NotSquareError
        If the number of outputs differs from the number of inputs.
    NonFiniteError
        If any entry is NaN or infinite.
    EntryRangeError
        If an entry exceeds :data:`MAX_ENTRY` in magnitude (products would overflow).
    NotRealError
        If an entry is complex (nonzero imaginary part), a string, a boolean or another
        non-number.
    """

    # array_like on input, read-only float64 ndarrays after __post_init__
    A: Any
    B: Any
    C: Any
    D: Any = None
    name: str = ""

    def __post_init__(self) -> None:
        A = _as_matrix("A", self.A, ndim_hint="col")
        B = _as_matrix("B", self.B, ndim_hint="col")
        C = _as_matrix("C", self.C, ndim_hint="row")
        n = A.shape[0]
        if A.shape[0] != A.shape[1]:
            raise DimensionError(f"argument 'A': must be square, got shape {A.shape}")
        if n == 0:
            raise DimensionError("argument 'A': the plant must have at least one state")
        if B.shape[0] != n:
            raise DimensionError(f"argument 'B': expected {n} rows to match A, got shape {B.shape}")
        if C.shape[1] != n:
            raise DimensionError(
                f"argument 'C': expected {n} columns to match A, got shape {C.shape}"
            )
        m_in, m_out = B.shape[1], C.shape[0]
        if m_in != m_out:
            raise NotSquareError(
                f"arguments 'B', 'C': the transfer matrix must be square, got {m_out} outputs "
                f"and {m_in} inputs"
            )
        if self.D is None:
            D = np.zeros((m_out, m_in))
            D.setflags(write=False)
        else:
            D = _as_matrix("D", self.D, ndim_hint="row")
            if D.shape != (m_out, m_in):
                raise DimensionError(
                    f"argument 'D': expected shape {(m_out, m_in)}, got {D.shape}"
                )
        object.__setattr__(self, "A", A)
        object.__setattr__(self, "B", B)
        object.__setattr__(self, "C", C)
        object.__setattr__(self, "D", D)

    # ------------------------------------------------------------------ sizes
    @property
    def n_states(self) -> int:
        """Number of states ``n``."""
        return int(self.A.shape[0])

    @property
    def n_io(self) -> int:
        """Number of inputs (= number of outputs) ``m``."""
        return int(self.B.shape[1])

    @property
    def is_siso(self) -> bool:
        """Whether the plant has one input and one output."""
        return self.n_io == 1

    # ------------------------------------------------------------- conversions
    @classmethod
    def from_tf(cls, num: Sequence[float] | ArrayLike, den: Sequence[float] | ArrayLike,
                *, name: str = "") -> Plant:
        """Build a SISO plant from transfer-function coefficients (highest power first).

        Parameters
        ----------
        num, den : array_like, shape (k,)
            Numerator and denominator coefficients; ``len(num) <= len(den)`` (proper).
        name : str, optional
            Label of the plant.

        Returns
        -------
        Plant
            The controllable canonical realization (balanced-free, exact coefficients).

        Raises
        ------
        DimensionError
            If the transfer function is improper, the denominator is zero, or the
            coefficient arrays are not 1-D.
        NonFiniteError
            If a coefficient is NaN or infinite.
        """
        for label, value in (("num", num), ("den", den)):
            bad = _entry_kind_error(label, np.asarray(value))
            if bad is not None:
                raise bad
        numa = np.atleast_1d(np.array(num, dtype=float))
        dena = np.atleast_1d(np.array(den, dtype=float))
        for label, arr in (("num", numa), ("den", dena)):
            if arr.ndim != 1:
                raise DimensionError(f"argument {label!r}: expected a 1-D coefficient array")
            if not np.all(np.isfinite(arr)):
                raise NonFiniteError(f"argument {label!r}: coefficients must be finite")
        dena = np.trim_zeros(dena, "f")
        numa = np.trim_zeros(numa, "f")
        if dena.size == 0:
            raise DimensionError("argument 'den': the denominator is zero")
        if numa.size == 0:
            numa = np.zeros(1)
        if numa.size > dena.size:
            raise DimensionError(
                "arguments 'num', 'den': the transfer function is improper "
                f"(numerator degree {numa.size - 1} > denominator degree {dena.size - 1})"
            )
        n = dena.size - 1
        if n == 0:
            raise DimensionError("argument 'den': the plant must have at least one pole")
        lead = dena[0]
        a = dena[1:] / lead
        bnum = np.concatenate([np.zeros(dena.size - numa.size), numa]) / lead
        d = bnum[0]
        c = bnum[1:] - d * a
        A = np.zeros((n, n))
        A[0, :] = -a
        A[1:, :-1] = np.eye(n - 1)
        B = np.zeros((n, 1))
        B[0, 0] = 1.0
        C = c.reshape(1, n)
        return cls(A, B, C, np.array([[d]]), name=name)

    @classmethod
    def from_control(cls, sys: Any, *, name: str = "") -> Plant:
        """Build a plant from a python-control ``StateSpace`` or ``TransferFunction``.

        Parameters
        ----------
        sys : control.StateSpace or control.TransferFunction
            A continuous-time LTI system.
        name : str, optional
            Label of the plant.

        Raises
        ------
        TypeError
            If ``sys`` is not a python-control LTI object or is discrete-time.
        """
        import control

        if isinstance(sys, control.TransferFunction):
            if sys.ninputs == 1 and sys.noutputs == 1:
                num = np.asarray(sys.num[0][0], dtype=float)
                den = np.asarray(sys.den[0][0], dtype=float)
                if sys.dt not in (0, None):
                    raise TypeError("argument 'sys': only continuous-time systems are supported")
                return cls.from_tf(num, den, name=name)
            return cls._from_mimo_tf(sys, name=name)
        if isinstance(sys, control.FrequencyResponseData):
            from nicert.errors import FrequencyDataError
            raise FrequencyDataError(
                "argument 'sys': a FrequencyResponseData is measured data, not a model; fit "
                "one with nicert.fit_ni(frd) and use its .plant")
        if not isinstance(sys, control.StateSpace):
            raise TypeError(
                "argument 'sys': expected a python-control StateSpace or TransferFunction, "
                f"got {type(sys).__name__}"
            )
        if sys.dt not in (0, None):
            raise TypeError("argument 'sys': only continuous-time systems are supported")
        return cls(np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C), np.asarray(sys.D),
                   name=name)

    @classmethod
    def _from_mimo_tf(cls, sys: Any, *, name: str) -> Plant:
        """Realize a MIMO transfer matrix entry by entry (non-minimal; certify reduces it).

        python-control's own ``tf2ss`` needs slycot for MIMO systems; this realization does
        not. Entry ``(i, j)`` contributes its controllable canonical form, driven by input
        ``j`` and read by output ``i``.
        """
        if sys.ninputs != sys.noutputs:
            raise NotSquareError(
                f"argument 'sys': the transfer matrix must be square, got {sys.noutputs} "
                f"outputs and {sys.ninputs} inputs")
        m = sys.ninputs
        blocks = []
        D = np.zeros((m, m))
        for i in range(m):
            for j in range(m):
                num = np.asarray(sys.num[i][j], dtype=float)
                den = np.asarray(sys.den[i][j], dtype=float)
                if not np.any(num):
                    continue
                if np.trim_zeros(den, "f").size == 1:  # a constant entry
                    D[i, j] += float(np.trim_zeros(num, "f")[-1] if num.size else 0.0) / float(
                        np.trim_zeros(den, "f")[0])
                    continue
                p = cls.from_tf(num, den)
                D[i, j] += p.D[0, 0]
                blocks.append((i, j, p))
        if not blocks:
            raise DimensionError("argument 'sys': the transfer matrix has no dynamics")
        n = sum(p.n_states for _, _, p in blocks)
        A = np.zeros((n, n))
        B = np.zeros((n, m))
        C = np.zeros((m, n))
        k = 0
        for i, j, p in blocks:
            q = p.n_states
            A[k:k + q, k:k + q] = p.A
            B[k:k + q, j] = p.B[:, 0]
            C[i, k:k + q] = p.C[0]
            k += q
        return cls(A, B, C, D, name=name)

    def to_control(self) -> Any:
        """Return the plant as a python-control ``StateSpace``."""
        import control

        return control.ss(self.A, self.B, self.C, self.D)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, name: str = "",
                  found: Sequence[str] | None = None) -> Plant:
        """Build a plant from a mapping: ``A``, ``B``, ``C`` (optional ``D``), or second order.

        Keys are read in any letter case (:func:`nicert.models.files.canonical`). A mapping
        with ``M`` and ``K`` is a second-order model (see
        :data:`nicert.models.files.SECOND_ORDER_RULE` and :meth:`from_second_order`).

        Parameters
        ----------
        data : mapping
            The matrices (nested lists, arrays or ``scipy.sparse`` matrices) and an optional
            ``name``.
        name : str, optional
            Label of the plant; overrides ``data["name"]``.
        found : sequence of str, optional
            The keys of the file the data came from (for the message of a missing key).

        Raises
        ------
        PlantFileError
            If a required key is missing (the message lists the keys found), or a
            second-order mapping holds both ``D`` and ``E``.
        """
        from nicert.models.files import SECOND_ORDER_RULE, canonical

        keys = list(found) if found is not None else [str(k) for k in data]
        d = canonical(data)
        label = name or str(d.get("name", ""))

        def given(key: str) -> Any:
            v = d.get(key)
            return None if v is None or np.size(v) == 0 else v

        if "M" in d or "K" in d:
            missing = [k for k in ("M", "K", "B") if given(k) is None]
            cpos = given("C") if given("C") is not None else given("Cp")
            if cpos is None:
                missing.append("C")
            if missing:
                raise PlantFileError(
                    f"second-order plant data lack the key(s) {', '.join(missing)}; keys "
                    f"found: {', '.join(keys) or 'none'} ({SECOND_ORDER_RULE})")
            if given("E") is not None and given("D") is not None:
                raise PlantFileError(
                    "second-order plant data hold both E and D: which is the damping is "
                    f"ambiguous ({SECOND_ORDER_RULE})")
            damping = given("E") if given("E") is not None else given("D")
            return cls.from_second_order(d["M"], damping, d["K"], d["B"], cpos, given("Cv"),
                                         name=label)
        missing = [k for k in ("A", "B", "C") if k not in d]
        if missing:
            raise PlantFileError(f"plant data lack the key(s) {', '.join(missing)}; keys found: "
                                 f"{', '.join(keys) or 'none'} (a first-order plant needs A, B, "
                                 "C and optionally D; a second-order one M, K, B, C)")
        return cls(d["A"], d["B"], d["C"], given("D"), name=label)

    @classmethod
    def from_second_order(cls, M: ArrayLike, D: ArrayLike | None, K: ArrayLike, B: ArrayLike,
                          C_pos: ArrayLike, C_vel: ArrayLike | None = None, *,
                          name: str = "") -> Plant:
        """Build a plant from ``M q'' + D q' + K q = B u``, ``y = C_pos q + C_vel q'``.

        The realization is in the coordinates ``x = [q; q']`` (see
        :mod:`nicert.models.second_order`). ``M``, ``D``, ``K`` travel with the plant in
        :attr:`memo` (key ``"second_order"``), so :func:`nicert.certify` can try
        ``Y = blkdiag(K^-1, M^-1)`` on this realization before any reduction.

        Parameters
        ----------
        M : array_like, shape (p, p)
            Mass matrix (invertible).
        D : array_like, shape (p, p), or None
            Damping matrix (``None``: no damping). Not a feedthrough.
        K : array_like, shape (p, p)
            Stiffness matrix.
        B : array_like, shape (p, m)
            Force input map.
        C_pos : array_like, shape (m, p)
            Position output map.
        C_vel : array_like, shape (m, p), optional
            Velocity output map.
        name : str, optional
            Label of the plant.

        Returns
        -------
        Plant
            ``G(s) = (C_pos + s C_vel) (M s^2 + D s + K)^{-1} B`` with ``2p`` states.

        Raises
        ------
        DimensionError
            If the shapes do not fit together or ``M`` is singular.
        NonFiniteError, NotRealError, EntryRangeError
            As for :class:`Plant`, naming the argument.
        """
        from nicert.models.second_order import SecondOrderError, realize

        Mm = _as_matrix("M", M, ndim_hint="col")
        Km = _as_matrix("K", K, ndim_hint="col")
        Dm = np.zeros_like(Mm) if D is None else _as_matrix("D", D, ndim_hint="col")
        Bm = _as_matrix("B", B, ndim_hint="col")
        Cp = _as_matrix("C_pos", C_pos, ndim_hint="row")
        Cv = None if C_vel is None else _as_matrix("C_vel", C_vel, ndim_hint="row")
        try:
            so = realize(Mm, Dm, Km, Bm, Cp, Cv)
        except SecondOrderError as exc:
            raise DimensionError(str(exc)) from None
        plant = cls(so.A, so.B, so.C, None, name=name)
        plant.memo["second_order"] = so
        return plant

    def to_dict(self) -> dict[str, Any]:
        """Return the plant as a JSON-ready dictionary of nested lists."""
        return {"name": self.name, "A": self.A.tolist(), "B": self.B.tolist(),
                "C": self.C.tolist(), "D": self.D.tolist()}

    @classmethod
    def from_file(cls, path: str | Path) -> Plant:
        """Load a plant from a ``.json``, ``.npz`` or MATLAB ``.mat`` file.

        The file holds ``A``, ``B``, ``C`` and optionally ``D`` (first order) or ``M``, ``K``,
        ``B``, ``C`` and optionally the damping ``E`` or ``D`` and ``Cv`` (second order), in
        any letter case, dense or sparse (see :mod:`nicert.models.files`).

        Parameters
        ----------
        path : str or Path
            The file; its suffix selects the format.

        Raises
        ------
        PlantFileError
            If the file is missing, of an unknown type, unreadable, or lacks a key (the
            message lists the keys found).
        SizeLimitError
            If a sparse matrix is too large to densify.
        """
        from nicert.models.files import read_file

        data, found = read_file(path)
        return cls.from_dict(data, name=str(data.get("name", "")) or Path(path).stem,
                             found=found)

    def save(self, path: str | Path) -> None:
        """Write the plant to a ``.json``, ``.npz`` or ``.mat`` file (by suffix).

        The first-order realization is written (for a plant built by
        :meth:`from_second_order`, the ``[q; q']`` one); :meth:`from_file` reads it back.

        Parameters
        ----------
        path : str or Path
            The file; its suffix selects the format.

        Raises
        ------
        PlantFileError
            If the suffix is not one of the three.
        """
        p = Path(path)
        suffix = p.suffix.lower()
        if suffix == ".json":
            p.write_text(json.dumps(self.to_dict()))
        elif suffix == ".npz":
            np.savez(p, A=self.A, B=self.B, C=self.C, D=self.D, name=self.name)
        elif suffix == ".mat":
            import scipy.io

            mats: dict[str, Any] = {"A": self.A, "B": self.B, "C": self.C, "D": self.D}
            if self.name:  # an empty string is stored as an empty array
                mats["name"] = self.name
            scipy.io.savemat(p, mats)
        else:
            raise PlantFileError(f"plant file {str(p)!r}: unknown type {suffix!r}")

    # ------------------------------------------------------------- properties
    def poles(self) -> NDArray[np.complex128]:
        """Eigenvalues of ``A`` (the poles of a minimal realization)."""
        if "_eigen" in self.__dict__:  # the eigen-decomposition is cached: reuse it
            return np.array(self._eigen[0])
        scaled = self.__dict__.get("_scaled")
        if scaled is not None and "_eigen" in scaled.__dict__:  # that of the scaled plant
            return np.asarray(scaled._eigen[0] * self.scaling().alpha, dtype=complex)
        return np.asarray(np.linalg.eigvals(self.A), dtype=complex)

    def eigen(self) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        """``numpy.linalg.eig(A)``, computed once per plant and cached.

        Returns
        -------
        (ndarray, ndarray)
            Eigenvalues, shape ``(n,)``, and eigenvectors, shape ``(n, n)`` (read-only).
        """
        return self._eigen

    @cached_property
    def _eigen(self) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
        lam, V = np.linalg.eig(self.A)
        lam, V = np.asarray(lam, dtype=complex), np.asarray(V, dtype=complex)
        lam.setflags(write=False)
        V.setflags(write=False)
        return lam, V

    def dc_gain(self) -> Array:
        """``G(0) = D - C A^{-1} B``.

        Raises
        ------
        ZeroDivisionError
            If ``A`` is singular (a pole at the origin): ``G(0)`` is not defined.
        """
        if self._dc_gain is None:
            raise ZeroDivisionError("G(0) is undefined: A is singular (a pole at the origin)")
        return self._dc_gain.copy()

    @cached_property
    def _dc_gain(self) -> Array | None:
        # LAPACK's getrf/getrs directly (what lu_factor/lu_solve call, without their
        # validation, a tenth of the cost at n = 10)
        getrf, getrs = sla.get_lapack_funcs(("getrf", "getrs"), (self.A,))
        lu, piv, info = getrf(self.A)
        if info < 0:  # pragma: no cover - an illegal argument
            raise ValueError(f"getrf: illegal argument {-info}")
        if np.abs(lu.diagonal()).min() <= 1e-14 * max(np.abs(self.A).max(), 1e-300):
            return None
        X, info = getrs(lu, piv, self.B)
        if info != 0:  # pragma: no cover - an illegal argument
            raise ValueError(f"getrs: illegal argument {-info}")
        return np.asarray(self.D - self.C @ X)

    def freqresp(self, omega: ArrayLike) -> NDArray[np.complex128]:
        """Frequency response ``G(j omega)``.

        Parameters
        ----------
        omega : array_like, shape (k,)
            Angular frequencies in rad/s.

        Returns
        -------
        ndarray, shape (k, m, m)
            ``G(j omega_i)`` for each frequency. The realization is first balanced by the
            diagonal state scaling of :meth:`scaling` (which leaves ``G`` unchanged and keeps
            badly scaled models accurate), then reduced to Hessenberg form, so each frequency
            costs ``O(n^2)``.
        """
        w = np.atleast_1d(np.asarray(omega, dtype=float))
        t = self.scaling().t
        Ab = self.A / t[:, None] * t[None, :]
        H, Q = sla.hessenberg(Ab, calc_q=True)
        Bh = Q.T @ (self.B / t[:, None])
        Ch = (self.C * t[None, :]) @ Q
        n = self.n_states
        out = np.empty((w.size, self.n_io, self.n_io), dtype=complex)
        eye = np.eye(n)
        for i, wi in enumerate(w):
            X = np.linalg.solve(1j * wi * eye - H, Bh)
            out[i] = Ch @ X + self.D
        return out

    def scaling(self) -> Scaling:
        """A diagonal balancing of the realization with frequency, input and output scales.

        Computed once per plant (the plant is immutable) and cached.

        Returns
        -------
        Scaling
            ``T`` from :func:`scipy.linalg.matrix_balance` of ``[[A, B], [C, 0]]`` (only the
            state part is used, so the input/output coordinates are untouched), then
            powers of two that bring the Frobenius norms of ``A``, ``B`` and ``C`` near one
            (every factor a power of two: the scaling is exact in floating point as long as
            no scaled entry leaves the normal range, which is checked -- the plant must scale
            back to the data exactly; if it does not, the exponents of ``alpha``, ``beta``,
            ``gamma`` are halved until it does, then the state scaling alone or none is used).
        """
        return self._scaling

    @cached_property
    def _scaling(self) -> Scaling:
        t, alpha, beta, gamma = _scale_stack([self])[0]
        if "_scaling" in self.__dict__:  # the first candidate was exact (it is cached)
            return self.__dict__["_scaling"]
        # exact only while no scaled entry leaves the normal range (an underflowed coupling
        # would change the plant, and decouple blocks the data couple): if it does not, the
        # exponents of the factors are halved until it does (at the end: no scaling)
        for _ in range(11):
            alpha, beta, gamma = (float(2.0 ** math.trunc(math.log2(f) / 2))
                                  for f in (alpha, beta, gamma))
            sc = Scaling(t=t, alpha=alpha, beta=beta, gamma=gamma)
            if self._exact(sc):  # (the scaled plant it built is kept as ``_scaled``)
                return sc
            if alpha == beta == gamma == 1.0:
                break
        for tt in (t, np.ones(self.n_states)):
            tt.setflags(write=False)
            sc = Scaling(t=tt, alpha=1.0, beta=1.0, gamma=1.0)
            if self._exact(sc):
                return sc
        return sc  # pragma: no cover - the identity scaling is exact

    @classmethod
    def _trusted(cls, A: Array, B: Array, C: Array, D: Array, name: str) -> Plant:
        """A plant from float64 matrices taken from validated plants (no copies, no
        validation; the arrays are made read-only). For nicert's own use only: the scaled
        plants of :func:`_scale_stack` and the members decoded by :mod:`nicert.batch.wire`."""
        p = object.__new__(cls)
        for key, val in (("A", A), ("B", B), ("C", C), ("D", D)):
            val.setflags(write=False)
            object.__setattr__(p, key, val)
        object.__setattr__(p, "name", name)
        return p

    def _exact(self, sc: Scaling) -> bool:
        """Whether the plant in the coordinates of ``sc`` is exact (it scales back to the data).

        If it is, it is kept as the cached scaled plant (:meth:`scaled`).
        """
        try:
            p = self._scaled_by(sc)
        except NicertError:  # a scaled entry beyond the accepted range (e.g. D / (beta gamma))
            return False
        t = sc.t
        with np.errstate(all="ignore"):
            ok = bool(np.array_equal(p.A * sc.alpha * t[:, None] / t[None, :], self.A)
                      and np.array_equal(p.B * (sc.alpha * sc.beta) * t[:, None], self.B)
                      and np.array_equal(p.C * sc.gamma / t[None, :], self.C)
                      and np.array_equal(p.D * (sc.beta * sc.gamma), self.D))
        if ok:
            self.__dict__["_scaled"] = p
        return ok

    def scaled(self, sc: Scaling | None = None) -> tuple[Plant, Scaling]:
        """Return the plant in the coordinates of a scaling.

        Parameters
        ----------
        sc : Scaling, optional
            The scaling to apply (default :meth:`scaling`).

        Returns
        -------
        (Plant, Scaling)
            The scaled plant ``G(alpha s) / (beta gamma)`` and the scaling used.
        """
        if sc is None or sc is self.scaling():
            return self._scaled, self.scaling()
        return self._scaled_by(sc), sc

    @cached_property
    def _scaled(self) -> Plant:
        return self._scaled_by(self.scaling())

    def _scaled_by(self, sc: Scaling) -> Plant:
        t = sc.t
        At = self.A / t[:, None] * t[None, :] / sc.alpha
        Bt = self.B / t[:, None] / (sc.alpha * sc.beta)
        Ct = self.C * t[None, :] / sc.gamma
        return Plant(At, Bt, Ct, self.D / (sc.beta * sc.gamma), name=self.name)

    @cached_property
    def memo(self) -> dict[str, Any]:
        """Per-plant store for derived data (the plant is immutable), e.g. ``prepare``'s."""
        return {}

    def __getstate__(self) -> dict[str, Any]:
        """Pickle the matrices and the name only: caches are recomputed where needed."""
        return {k: self.__dict__[k] for k in ("A", "B", "C", "D", "name")}

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Restore the matrices read-only (the caches rely on it)."""
        for k in ("A", "B", "C", "D"):
            arr = np.array(state[k], dtype=float)
            arr.setflags(write=False)
            state[k] = arr
        self.__dict__.update(state)

    def __repr__(self) -> str:
        label = f" {self.name!r}" if self.name else ""
        return f"Plant{label}(n={self.n_states}, m={self.n_io})"


@lru_cache(maxsize=8)
def _gebal(char: str) -> Any:
    """LAPACK's ``gebal`` for arrays of type ``char`` (looked up once)."""
    return sla.get_lapack_funcs("gebal", (np.zeros((1, 1), dtype=char),))


def balance(A: Array) -> tuple[Array, Array]:
    """``scipy.linalg.matrix_balance(A, permute=False, separate=True)``: ``(A_b, s)``.

    LAPACK's ``gebal`` (scaling only) called directly, as ``matrix_balance`` calls it: the
    same balanced matrix and powers of two ``s`` (``A_b = S^{-1} A S``), without scipy's
    per-call validation (a third of the cost at n = 10). Raises ``ValueError`` for
    non-finite entries, as scipy does.
    """
    if not np.isfinite(A).all():
        raise ValueError("array must not contain infs or NaNs")
    gebal = _gebal(A.dtype.char)
    Ab, lo, hi, ps, info = gebal(A, scale=1, permute=0, overwrite_a=0)
    if info < 0:  # pragma: no cover - an illegal argument
        raise ValueError(f"gebal: illegal argument {-info}")
    s = np.ones(A.shape[0])
    s[lo:hi + 1] = ps[lo:hi + 1]
    return Ab, s


def _pow2_fro(X: Array) -> Array:
    """The Frobenius norm of each matrix of a stack rounded to a power of two (1 if 0 or not
    finite): scaling by it is exact, so the scaled plant has exactly the transfer function
    ``G(alpha s) / (beta gamma)`` of the data."""
    with np.errstate(all="ignore"):
        v = np.sqrt(np.sum(X * X, axis=(1, 2)))
        good = (v > 0) & np.isfinite(v)
        return np.where(good, 2.0 ** np.round(np.log2(np.where(good, v, 1.0))), 1.0)


def _scale_stack(plants: Sequence[Plant]) -> list[tuple[Array, float, float, float]]:
    """The first candidate of :meth:`Plant.scaling` for plants of one size, cached if exact.

    ``T`` from one ``gebal`` per member (:func:`balance` of ``[[A, B], [C, 0]]``), the powers
    of two ``alpha``, ``beta``, ``gamma`` and the exactness test of :meth:`Plant._exact` (the
    scaled matrices within :data:`MAX_ENTRY`, and scaling back gives the data) as array
    expressions over the stack; each member's arithmetic is its own, element by element. For
    a member the candidate is exact for, its :class:`Scaling` and scaled plant are cached;
    the others take the rest of :meth:`Plant.scaling` (halved exponents).

    Returns
    -------
    list of (ndarray, float, float, float)
        Per member: ``t`` (read-only) and the candidate ``alpha``, ``beta``, ``gamma``.
    """
    k = len(plants)
    n, m = plants[0].n_states, plants[0].n_io
    A = np.stack([p.A for p in plants])
    B = np.stack([p.B for p in plants])
    C = np.stack([p.C for p in plants])
    D = np.stack([p.D for p in plants])
    M = np.zeros((k, n + m, n + m))
    M[:, :n, :n] = A
    M[:, :n, n:] = B
    M[:, n:, :n] = C
    t = np.stack([balance(M[i])[1][:n] for i in range(k)])
    ti, tj = t[:, :, None], t[:, None, :]
    At = A / ti * tj
    alpha = _pow2_fro(At)
    a3 = alpha[:, None, None]
    beta = _pow2_fro(B / ti / a3)
    gamma = _pow2_fro(C * tj)
    b3, g3 = beta[:, None, None], gamma[:, None, None]
    with np.errstate(all="ignore"):
        # what Plant._scaled_by builds, and the checks of its validation and of _exact
        As, Bs, Cs, Ds = At / a3, B / ti / (a3 * b3), C * tj / g3, D / (b3 * g3)
        ok = np.ones(k, dtype=bool)
        for X in (As, Bs, Cs, Ds):
            ok &= np.all(np.isfinite(X), axis=(1, 2))
            ok &= np.max(np.abs(X), axis=(1, 2), initial=0.0) <= MAX_ENTRY
        ok &= np.all(As * a3 * ti / tj == A, axis=(1, 2))
        ok &= np.all(Bs * (a3 * b3) * ti == B, axis=(1, 2))
        ok &= np.all(Cs * g3 / tj == C, axis=(1, 2))
        ok &= np.all(Ds * (b3 * g3) == D, axis=(1, 2))
    out = []
    for i, p in enumerate(plants):
        ts = t[i].copy()
        ts.setflags(write=False)
        f = (float(alpha[i]), float(beta[i]), float(gamma[i]))
        if ok[i]:
            p.__dict__["_scaling"] = Scaling(t=ts, alpha=f[0], beta=f[1], gamma=f[2])
            p.__dict__["_scaled"] = Plant._trusted(As[i].copy(), Bs[i].copy(), Cs[i].copy(),
                                                   Ds[i].copy(), p.name)
        out.append((ts, *f))
    return out


def fill_caches(plants: Sequence[Plant]) -> None:
    """Compute :meth:`Plant.scaled` and the ``eig`` of each scaled plant for a group at once.

    The scalings are each plant's own (:meth:`Plant.scaling`, one ``gebal`` per member); the
    eigen-decompositions of the scaled plants of one order are one batched
    :func:`numpy.linalg.eig` (the same LAPACK routine on each member's matrix), written into
    each scaled plant's :meth:`Plant.eigen` cache. Plants whose caches are filled already
    are left alone; a stack LAPACK fails on is computed member by member.

    Parameters
    ----------
    plants : sequence of Plant
    """
    todo: dict[tuple[int, int], list[Plant]] = {}
    for p in plants:
        if "_scaling" not in p.__dict__:
            todo.setdefault((p.n_states, p.n_io), []).append(p)
    for same in todo.values():
        _scale_stack(same)
    groups: dict[int, list[Plant]] = {}
    for p in plants:
        sp = p.scaled()[0]
        if "_eigen" not in sp.__dict__:
            groups.setdefault(sp.n_states, []).append(sp)
    for group in groups.values():
        if len(group) < 2:
            continue
        A = np.stack([sp.A for sp in group])
        try:
            lam, V = np.linalg.eig(A)
        except np.linalg.LinAlgError:
            continue  # each member's own eig then raises (or not) when it is asked for
        lam, V = np.asarray(lam, dtype=complex), np.asarray(V, dtype=complex)
        for k, sp in enumerate(group):
            lk, vk = lam[k].copy(), V[k].copy()
            lk.setflags(write=False)
            vk.setflags(write=False)
            sp.__dict__["_eigen"] = (lk, vk)
