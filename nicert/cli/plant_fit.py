"""What the CLI uses for a plant it is given: defaults derived from the plant, and the named
warnings a run outside the theory carries.

With ``--plant`` no parameter of the paper's MEMS example is used. Each value the user did
not give is derived from the plant and printed with the rule that gave it, or the option is
required:

* ``k_h = 0.5 sup k_h`` (Theorem 2's bound ``sup k_h = 1 / lambda_max(G(0))``) for a plant
  certified NI; Section IV chooses ``k_h = 0.4939`` under its bound ``0.9868``, a ratio of
  0.50. Required for a plant that is not certified NI or has no finite bound.
* ``omega_h = k_h omega_1``, ``omega_1`` the first resonance (the lowest natural frequency
  ``|p|`` of a pole with damping ratio below ``1/sqrt(2)``: a second-order mode has a peak
  only then): the HIGS turns from gain to integrator at ``omega_h / k_h``, put at the
  resonance. Section IV chooses ``omega_h = 1.1705e4`` rad/s with ``k_h = 0.4939`` and the
  resonance at 3.725 kHz, ``omega_h / k_h = 1.01 omega_1``. Required for a plant without a
  resonance.
* ``t_final``: ten time constants ``1 / |Re p|`` of the slowest mode, a lightly damped or
  lossless mode counted at most 200 of its periods (the HIGS adds the damping).
* the frequency band of ``nicert df``: a decade below the smallest and above the largest
  pole magnitude.

Poles at the origin set no scale. The functions are pure (no printing); the commands print.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "BAND_DECADE",
    "KH_FRACTION",
    "OMEGA_H_RATIO",
    "Setting",
    "TheoryWarning",
    "band_default",
    "first_resonance",
    "horizon_default",
    "kh_default",
    "omega_h_default",
    "preamble_json",
    "preamble_lines",
    "save_figure",
    "theory_warnings",
]

#: Section IV of the paper: k_h, omega_h, the bound on k_h it states, the first resonance.
PAPER_KH = 0.4939
PAPER_OMEGA_H = 1.1705e4
PAPER_KH_BOUND = 0.9868
PAPER_RESONANCE_HZ = 3725.0

#: ``k_h`` default as a fraction of ``sup k_h`` (Section IV: 0.4939 / 0.9868 = 0.50).
KH_FRACTION = 0.5
#: ``omega_h / k_h`` default as a multiple of the first resonance (Section IV: 1.01).
OMEGA_H_RATIO = 1.0
#: Horizon: time constants of the slowest mode, and at most this many of its periods.
TIME_CONSTANTS = 10.0
MAX_PERIODS = 200.0
#: Band of ``nicert df``: this factor below / above the smallest / largest pole magnitude.
BAND_DECADE = 10.0
#: A pole with damping ratio below this is a resonance (``|G|`` peaks only then).
RESONANCE_DAMPING = 1.0 / math.sqrt(2.0)

_PAPER_KH_RATIO = PAPER_KH / PAPER_KH_BOUND
_PAPER_OMEGA_RATIO = PAPER_OMEGA_H / (PAPER_KH * 2.0 * math.pi * PAPER_RESONANCE_HZ)


@dataclass(frozen=True)
class Setting:
    """A parameter of a run and where its value came from.

    Attributes
    ----------
    name : str
        The option (``"k_h"``, ``"omega_h"``, ``"t_final"``, ``"band"``, ``"x0"``).
    value : float or tuple of float
        Its value (SI units: rad/s, s, Hz for the band).
    origin : str
        How it was chosen, for people (a rule with its numbers, or ``"paper, Section IV"``).
    unit : str
        Unit of ``value`` for people (``"rad/s"``, ``"s"``, ``"Hz"``, or empty).
    """

    name: str
    value: Any
    origin: str
    unit: str = ""


@dataclass(frozen=True)
class TheoryWarning:
    """A run outside the theory: a short name and a sentence.

    Attributes
    ----------
    name : str
        ``"not_ni"``, ``"ni_unproven"``, ``"origin_pole"``, ``"feedthrough"`` or
        ``"kh_outside"``.
    text : str
        What is outside the theory and what that means for the figures.
    """

    name: str
    text: str

    def __str__(self) -> str:
        return f"[{self.name}] {self.text}"


def _nonzero_poles(plant: Any) -> Any:
    """Poles that set a scale: all of them when ``A`` is nonsingular, else those with
    ``|p| > 1e-6 ||A||_2`` (a defective origin pole is computed ~ sqrt(eps) ||A|| off)."""
    p = np.asarray(plant.poles(), dtype=complex)
    try:
        plant.dc_gain()
    except ZeroDivisionError:
        floor = 1e-6 * float(np.linalg.norm(plant.A, 2))
        return p[np.abs(p) > floor]
    return p


def first_resonance(plant: Any) -> float | None:
    """The first resonance of a plant in rad/s, or None.

    Parameters
    ----------
    plant : Plant

    Returns
    -------
    float or None
        The smallest ``|p|`` over poles with ``Im p > 0`` and damping ratio
        ``-Re p / |p| < 1/sqrt(2)``.
    """
    p = _nonzero_poles(plant)
    p = p[p.imag > 0]
    zeta = -p.real / np.abs(p)
    res = np.abs(p[zeta < RESONANCE_DAMPING])
    return float(np.min(res)) if res.size else None


def kh_default(plant: Any, cert: Any) -> Setting:
    """``k_h = 0.5 sup k_h`` for a plant certified NI (equal gains for a bank).

    Parameters
    ----------
    plant : Plant
    cert : NICertificate
        The plant's certificate (its status decides whether a default exists).

    Returns
    -------
    Setting

    Raises
    ------
    ParameterError
        Naming ``--kh`` when the plant is not certified NI, has ``D != 0`` or ``sup k_h`` is
        not finite.
    """
    import nicert
    from nicert.errors import ParameterError

    if not cert.is_ni:
        raise ParameterError(f"argument '--kh': required for this plant (no default: it is "
                             f"not certified NI, status {cert.status}, so Theorem 2 gives no "
                             "gain bound to take a fraction of)")
    if np.any(plant.D):
        raise ParameterError("argument '--kh': required for this plant (no default: it has a "
                             "feedthrough D != 0, and Theorem 2 assumes D = 0)")
    try:
        sup = nicert.admissible_kh(plant)
    except (ZeroDivisionError, ParameterError) as exc:
        raise ParameterError(f"argument '--kh': required for this plant (no default: {exc})"
                             ) from None
    if not math.isfinite(sup):
        raise ParameterError("argument '--kh': required for this plant (no default: every "
                             "k_h satisfies k_h lambda_max(G(0)) < 1)")
    k = KH_FRACTION * sup
    return Setting("k_h", k, f"{KH_FRACTION:g} x sup k_h = {KH_FRACTION:g} x {sup:.6g} "
                             f"(Theorem 2: 1/lambda_max(G(0)); Section IV: {PAPER_KH} = "
                             f"{_PAPER_KH_RATIO:.2f} x {PAPER_KH_BOUND})")


def omega_h_default(plant: Any, gains: Sequence[float]) -> Setting:
    """``omega_h = k_h omega_1`` per channel, ``omega_1`` the first resonance.

    Parameters
    ----------
    plant : Plant
    gains : sequence of float
        The HIGS gains ``k_i`` (one per channel).

    Returns
    -------
    Setting
        A float for one channel, a tuple for a bank.

    Raises
    ------
    ParameterError
        Naming ``--omega-h`` when the plant has no resonance.

    Notes
    -----
    The HIGS of equation (2) switches from gain to integrator around ``omega = omega_h /
    k_h`` (its describing function depends on ``k_h omega / omega_h`` only), so the rule puts
    that frequency at the resonance. It is invariant under a scaling of the plant's output
    (``G -> c G``, ``k_h -> k_h / c``, ``omega_h -> omega_h / c``), unlike a fixed fraction of
    ``omega_1``, and it is Section IV's choice: ``1.1705e4 / 0.4939 = 1.01 x 2 pi x 3.725
    kHz``.
    """
    from nicert.errors import ParameterError

    w1 = first_resonance(plant)
    if w1 is None:
        raise ParameterError("argument '--omega-h': required for this plant (no default: it "
                             "has no resonance, i.e. no pole with damping ratio below "
                             "1/sqrt(2), to take omega_h from)")
    ws = tuple(OMEGA_H_RATIO * float(k) * w1 for k in gains)
    return Setting("omega_h", ws[0] if len(ws) == 1 else ws, unit="rad/s",
                   origin=f"k_h x the first resonance {w1:.6g} rad/s ({w1 / (2 * math.pi):.4g} "
                          f"Hz): the HIGS turns from gain to integrator at omega_h/k_h = the "
                          f"resonance (Section IV: {PAPER_OMEGA_H:.5g}/{PAPER_KH} = "
                          f"{_PAPER_OMEGA_RATIO:.2f} x 2 pi x {PAPER_RESONANCE_HZ / 1e3:g} kHz)")


def horizon_default(plant: Any) -> Setting:
    """``t_final`` from the slowest mode: ten time constants, at most 200 periods.

    Parameters
    ----------
    plant : Plant

    Returns
    -------
    Setting

    Raises
    ------
    ParameterError
        Naming ``--t-final`` when no pole sets a time scale (all at the origin).
    """
    from nicert.errors import ParameterError

    p = _nonzero_poles(plant)
    best, which, rule = -1.0, 0j, ""
    for pi in p:
        rate = abs(pi.real)
        t = TIME_CONSTANTS / rate if rate > 0 else math.inf
        r = f"{TIME_CONSTANTS:g} time constants 1/|Re p|"
        if pi.imag != 0:
            t_per = MAX_PERIODS * 2 * math.pi / abs(pi)
            if t_per < t:
                t, r = t_per, f"{MAX_PERIODS:g} periods 2 pi/|p| (lightly damped)"
        if math.isfinite(t) and t > best:
            best, which, rule = t, pi, r
    if best <= 0:
        raise ParameterError("argument '--t-final': required for this plant (no default: "
                             "no pole away from the origin sets a time scale)")
    return Setting("t_final", float(best), f"{rule} of the slowest mode, p = {_fmt_pole(which)}",
                   "s")


def band_default(plant: Any) -> Setting:
    """The band of ``nicert df``: a decade around the pole magnitudes, in Hz.

    Parameters
    ----------
    plant : Plant

    Returns
    -------
    Setting
        ``value = (f_min, f_max)``.

    Raises
    ------
    ParameterError
        Naming ``--f-min`` / ``--f-max`` when every pole is at the origin.
    """
    from nicert.errors import ParameterError

    mag = np.abs(_nonzero_poles(plant))
    if not mag.size:
        raise ParameterError("arguments '--f-min', '--f-max': required for this plant (no "
                             "default: every pole is at the origin)")
    lo = float(np.min(mag)) / (2 * math.pi)
    hi = float(np.max(mag)) / (2 * math.pi)
    mags = f"{lo:.4g} Hz" if f"{lo:.4g}" == f"{hi:.4g}" else f"{lo:.4g} .. {hi:.4g} Hz"
    return Setting("band", (lo / BAND_DECADE, hi * BAND_DECADE),
                   f"a decade below / above the pole magnitudes {mags}", "Hz")


def _fmt_pole(p: complex) -> str:
    if p.imag == 0:
        return f"{p.real:.4g}"
    return f"{p.real:.4g} +/- {abs(p.imag):.4g}j"


def theory_warnings(plant: Any, cert: Any, gains: Sequence[float] | None) -> list[TheoryWarning]:
    """The named warnings of a run of the HIGS loop that Theorem 2 does not cover.

    Parameters
    ----------
    plant : Plant
    cert : NICertificate
        The plant's certificate.
    gains : sequence of float or None
        The HIGS gains of the run (None: not checked).

    Returns
    -------
    list of TheoryWarning
        Empty inside the theory.
    """
    import nicert
    from nicert.errors import ParameterError

    out: list[TheoryWarning] = []
    status = str(cert.status)
    if status == "not_ni":
        out.append(TheoryWarning("not_ni", "the plant is not NI (nicert certify gives a "
                                 "witness): Theorem 2 does not apply, the figures describe "
                                 "this loop with no stability guarantee"))
    elif status != "ni":
        out.append(TheoryWarning("ni_unproven", f"the NI property is not proved ({status}: "
                                 f"{cert.message}): Theorem 2 may not apply"))
    try:
        plant.dc_gain()
        origin = False
    except ZeroDivisionError:
        origin = True
        out.append(TheoryWarning("origin_pole", "a pole at the origin: G(0) is undefined and "
                                 "Theorem 2 (det A != 0) does not apply; no gain range, no W "
                                 "(free-body NI, 'nicert certify --free-body', does not "
                                 "change this: HIGS loops with free-body plants are not "
                                 "covered)"))
    if np.any(plant.D):
        out.append(TheoryWarning("feedthrough", "D != 0: Theorem 2 assumes a strictly proper "
                                 "plant (D = 0)"))
    if gains is not None and status == "ni" and not origin and not np.any(plant.D):
        try:
            adm = nicert.admissible_gains(plant, list(gains))
        except ParameterError:  # pragma: no cover - gains were validated by the HIGS
            adm = None
        if adm is not None and not adm.admissible:
            ks = ", ".join(f"{k:.6g}" for k in gains)
            if len(gains) == 1:
                rng = f"outside the admissible range (0, {adm.scale_sup * gains[0]:.6g})"
            else:
                rng = (f"outside the admissible region: lambda_max(K^1/2 G(0) K^1/2) = "
                       f"{adm.lambda_max:.6g} >= 1")
            out.append(TheoryWarning("kh_outside", f"k_h = {ks} is {rng} of Theorem 2: W is "
                                     "not positive definite, no stability guarantee"))
    return out


def preamble_lines(settings: Sequence[Setting], warnings: Sequence[TheoryWarning]) -> list[str]:
    """The summary lines that say where each default came from, then the warnings.

    Parameters
    ----------
    settings : sequence of Setting
        The values the user did not give.
    warnings : sequence of TheoryWarning

    Returns
    -------
    list of str
        ``defaults       name = value: origin`` lines, then ``warning        [name] text``.
    """
    def fmt(v: Any) -> str:
        if isinstance(v, tuple | list):
            return "(" + ", ".join(f"{x:.6g}" for x in v) + ")"
        return f"{v:.6g}"

    lines = [f"{'defaults' if i == 0 else '':<15}{s.name} = {fmt(s.value)}"
             f"{' ' + s.unit if s.unit else ''}: {s.origin}" for i, s in enumerate(settings)]
    lines += [f"warning        {w}" for w in warnings]
    return lines


def preamble_json(settings: Sequence[Setting], warnings: Sequence[TheoryWarning]
                  ) -> dict[str, Any]:
    """The ``defaults`` and ``warnings`` entries of a JSON summary.

    Parameters
    ----------
    settings : sequence of Setting
    warnings : sequence of TheoryWarning

    Returns
    -------
    dict
        ``{"defaults": {name: {"value", "unit", "origin"}}, "warnings": [{"name", "text"}]}``.
    """
    return {"defaults": {s.name: {"value": list(s.value) if isinstance(s.value, tuple)
                                  else s.value, "unit": s.unit, "origin": s.origin}
                             for s in settings},
            "warnings": [{"name": w.name, "text": w.text} for w in warnings]}


def save_figure(fig: Any, outdir: Path, name: str,
                warnings: Sequence[TheoryWarning] = ()) -> Path:
    """Write a figure as PNG (150 dpi), the run's warnings in red above it.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    outdir : Path
        Created if missing.
    name : str
        File name.
    warnings : sequence of TheoryWarning
        Drawn as the figure's super-title, one per line.

    Returns
    -------
    Path
        The file written.
    """
    if warnings:
        fig.suptitle("\n".join(f"WARNING {w}" for w in warnings), color="tab:red",
                     fontsize="x-small", wrap=True)
    outdir.mkdir(parents=True, exist_ok=True)
    path = outdir / name
    fig.savefig(path, dpi=150)
    return path
