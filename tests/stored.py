"""Test cases stored with their exact float bits, so a case is the same data on every BLAS.

A generator that moves a plant through ill-conditioned coordinates rounds differently under
another BLAS kernel (OpenBLAS picks one per processor), and the stored matrices are then a
different plant: a slow pole that was unstable becomes stable, a certified plant loses its
certificate. The cases below are built once by their recipe and kept in ``tests/data/*.npz``
(float64 bits, no text round trip); the tests load them and never rebuild them. Each test
still judges the stored data by the oracle where its verdict is at stake.

``python tests/stored.py NAME`` rewrites ``tests/data/NAME.npz`` from its recipe. Do it only
when a recipe is changed on purpose, and say in ``tests/data/README.md`` on which machine and
kernel it was run.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from functools import cache
from pathlib import Path

import numpy as np

from nicert import Plant
from nicert.models.families import random_ni_plant

DATA = Path(__file__).resolve().parent / "data"

Arrays = dict[str, np.ndarray]

#: ``random_ni_plant(damping=(1e-4, 1e-1), **kwargs)``: plants the float modal routes fail on
#: and the ``modal-refined`` route certifies (tests/test_refined_route.py). The first and last
#: were found on another machine; the rest replace three that the default kernel here had
#: rounded to plants with a pole in Re s > 0 (60-digit oracle) or that a float route
#: certified, found by a search over (n, rng, condition, decades, feedthrough) on it
REFINED_ROUTE: dict[str, dict[str, object]] = {
    "n40-1e6": {"n": 40, "m": 1, "rng": 1055419595, "condition": 1e6,
                "decades": 1.4786548079160262, "feedthrough": False},
    "n20-1e4": {"n": 20, "m": 1, "rng": 442430277, "condition": 1e4,
                "decades": 4.598458655396334, "feedthrough": False},
    "n10-1e4": {"n": 10, "m": 1, "rng": 1063608019, "condition": 1e4,
                "decades": 4.591426003661084, "feedthrough": True},
    "n20-1e6": {"n": 20, "m": 1, "rng": 1805244519, "condition": 1e6,
                "decades": 1.963964412505534, "feedthrough": True},
    "n20-1e6-b": {"n": 20, "m": 1, "rng": 1950238355, "condition": 1e6,
                  "decades": 3.3077341858043705, "feedthrough": True},
    # needs the second refinement pass (pairs coupled where |gap| > |E|): the safe pass
    # stalls and leaves slow poles unresolved ("poles (inf vs 1)")
    "n40-1e4": {"n": 40, "m": 1, "rng": 308637316, "condition": 1e4,
                "decades": 4.91026258826158, "feedthrough": False},
}


def _plant_arrays(p: Plant) -> Arrays:
    return {"A": p.A, "B": p.B, "C": p.C, "D": p.D}


def _refined_route() -> dict[str, Arrays]:
    out = {k: _plant_arrays(random_ni_plant(damping=(1e-4, 1e-1), **kw))  # type: ignore[arg-type]
           for k, kw in REFINED_ROUTE.items()}
    # the forged-candidate test's plant: |A||Y||C|^T >> |B| in its coordinates
    out["forged"] = _plant_arrays(random_ni_plant(
        10, 1, rng=1868500831, condition=1e4, damping=(1e-4, 1e-1), decades=4.48878187209734,
        feedthrough=True))
    return out


def _pole_enclosure() -> dict[str, Arrays]:
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import attacks
    import oracle

    # the first two seeds whose stored slow pole is unstable by the oracle (cond(T) = 1e4
    # rounds its real part by about 1e-6: for zeta = -1e-9 the sign is the rounding's)
    out = {}
    for zeta in (-1e-6, -1e-9):
        seed, kept = 0, 0
        while kept < 2:
            p = attacks.slow_unstable(seed, zeta, decades=4.0, cond=1e4, n_fast=5)
            if oracle.max_real_pole(p.A) > 0:
                out[f"slow-{seed}-{zeta:g}"] = _plant_arrays(p)
                kept += 1
            seed += 1
    # ||A|| = 7e12, n = 4: numpy's float eigenvalues all real (OpenBLAS Nehalem, Sandybridge,
    # Haswell, SkylakeX, Prescott), the exact ones -0.27 +- 5597j, +0.83 and -23.1; found by
    # a search over (rng, decades) for exactly that
    out["arb-structure"] = _plant_arrays(random_ni_plant(
        4, 1, rng=370956796, condition=1e6, damping=(1e-4, 1e-1),
        decades=4.411019295218394, feedthrough=True))
    return out


def _frequency() -> dict[str, Arrays]:
    # a plant whose float G(jw) is far off in cond(T) = 1e6 coordinates (frequency witness)
    out = {"ill-conditioned": _plant_arrays(random_ni_plant(
        4, 2, rng=1119149444, condition=1e6, damping=(1e-4, 1e-1),
        decades=3.3443349855044913, feedthrough=False))}
    # test_frequency's residue -psi psi^T at w = 1 and damped mode at w = 3, moved to
    # T = N(0, 1) + 3 I (the draw of T is portable, its products are not). Seed 2: of seeds
    # 0 .. 11 on the default kernel, half left the rounded pole undecided (an honest
    # inconclusive), the other half gave data with a proved frequency witness, as this is
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from test_frequency import residue_on_the_axis

    plant = residue_on_the_axis()
    T = np.random.default_rng(2).standard_normal((4, 4)) + 3 * np.eye(4)
    Ti = np.linalg.inv(T)
    out["residue-moved"] = _plant_arrays(Plant(T @ plant.A @ Ti, T @ plant.B, plant.C @ Ti,
                                               plant.D))
    return out


def _indefinite() -> dict[str, Arrays]:
    # Q diag(1 .. 1e-8, -1e-17) Q^T, n = 30: the forger's matrices of test_definiteness, kept
    # where the exact x^T M x < 0 at the float eigenvector x (float Cholesky of some BLAS
    # runs to completion on them)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from test_definiteness import _exact_quadratic_form, _symmetric

    out = {}
    for seed in range(40):
        rng = np.random.default_rng(500 + seed)
        Q, _ = np.linalg.qr(rng.standard_normal((30, 30)))
        lam = np.logspace(0.0, -8.0, 30)
        lam[-1] = -1e-17
        M = _symmetric(Q, lam)
        x = np.linalg.eigh(M)[1][:, 0]
        if _exact_quadratic_form(M, x) < 0:
            out[f"seed{500 + seed}"] = {"M": M, "x": x}
    return out


def _eigenpairs() -> dict[str, Arrays]:
    # test_adjoint_response's eigenpairs: A and numpy's float (lambda, V) of it
    out = {}
    for kind, n in (("gauss", 24), ("gauss", 90), ("scaled", 30)):
        rng = np.random.default_rng(n)
        if kind == "gauss":
            q = random_ni_plant(n, 1, rng=rng, damping=(1e-3, 1e-2), decades=2.0,
                                condition=None)
            T = rng.standard_normal((n, n)) / np.sqrt(n)
            A = T @ q.A @ np.linalg.inv(T)
        else:
            A = random_ni_plant(n, 1, rng=rng, condition=1e2, badly_scaled=True).scaled()[0].A
        lam, V = np.linalg.eig(A)
        out[f"{kind}-{n}"] = {"A": A, "lam": lam, "V": V}
    return out


def _chain(masses: list[float] | np.ndarray, springs: list[float] | np.ndarray,
           damping: float = 0.0, at: tuple[int, ...] = (0,)) -> Arrays:
    """A free-free chain (no spring to ground: K singular) with collocated force/position."""
    p = len(masses)
    K = np.zeros((p, p))
    for i, k in enumerate(springs):
        K[i, i] += k
        K[i + 1, i + 1] += k
        K[i, i + 1] -= k
        K[i + 1, i] -= k
    F = np.zeros((p, len(at)))
    for c, i in enumerate(at):
        F[i, c] = 1.0
    return _plant_arrays(Plant.from_second_order(np.diag(masses), damping * K if damping
                                                 else None, K, F, F.T))


def _modal(blocks: list[tuple[float, float, float, float]]) -> Arrays:
    """Modal pairs ``[q_i, v_i]``: ``q_i'' = -w2 q_i - d q_i' + b u``, ``y = sum c q_i``."""
    n = 2 * len(blocks)
    A = np.zeros((n, n))
    B = np.zeros((n, 1))
    C = np.zeros((1, n))
    for i, (w2, d, b, c) in enumerate(blocks):
        A[2 * i, 2 * i + 1] = 1.0
        A[2 * i + 1, 2 * i] = -w2
        A[2 * i + 1, 2 * i + 1] = -d
        B[2 * i + 1, 0] = b
        C[0, 2 * i] = c
    return {"A": A, "B": B, "C": C, "D": np.zeros((1, 1))}


def _rigid_mimo(R: list[list[float]]) -> Arrays:
    """``G(s) = R / s^2`` (two states per channel, ``[q; v]``)."""
    m = len(R)
    A = np.zeros((2 * m, 2 * m))
    A[:m, m:] = np.eye(m)
    B = np.vstack([np.zeros((m, m)), np.eye(m)])
    C = np.hstack([np.asarray(R, dtype=float), np.zeros((m, m))])
    return {"A": A, "B": B, "C": C, "D": np.zeros((m, m))}


def _free_body() -> dict[str, Arrays]:
    rng = np.random.default_rng(20261222)
    eps = 2.0 ** -40
    out = {
        "chain3": _chain([1.0, 2.0, 3.0], [1.0, 1.0]),
        "chain5_pow2_damped": _chain([0.5, 1.0, 2.0, 4.0, 1.0], [1e3, 2e3, 3e3, 4e3],
                                     damping=2.0 ** -10),
        "chain6_random": _chain(rng.uniform(0.5, 2.0, 6), np.round(rng.uniform(1, 9, 5))),
        "chain4_random_damped": _chain(rng.uniform(0.5, 2.0, 4), np.round(rng.uniform(1, 9, 3)),
                                       damping=1e-2),
        "modal_rigid": _modal([(0.0, 0.0, 1.0, 1.0), (4.0, 0.04, 1.0, 0.5),
                               (100.0, 0.2, 2.0, 1.0)]),
        "modal_damped_rigid": _modal([(0.0, 3.0, 1.0, 2.0), (25.0, 0.1, 1.0, 1.0)]),
        "double_negative": _modal([(0.0, 0.0, 1.0, -1.0)]),
        "integrator_negative": _modal([(0.0, 5.0, 1.0, -1.0)]),
        "modal_rigid_bad_mode": _modal([(0.0, 0.0, 1.0, 1.0), (9.0, 0.3, 1.0, -1.0)]),
        "mimo_sym": _rigid_mimo([[2.0, 1.0], [1.0, 1.0]]),
        "mimo_asym": _rigid_mimo([[1.0, 1.0], [0.0, 1.0]]),
        "mimo_edge_psd": _rigid_mimo([[1.0, 1.0], [1.0, 1.0 + eps]]),
        "mimo_edge_indef": _rigid_mimo([[1.0, 1.0], [1.0, 1.0 - eps]]),
    }
    A3 = np.diag([1.0, 1.0], 1)
    out["triple"] = {"A": A3, "B": np.array([[0.0], [0.0], [1.0]]),
                     "C": np.array([[1.0, 0.0, 0.0]]), "D": np.zeros((1, 1))}
    # a rigid mode plus a first-order lag -1/(s+1) (not in position/velocity form)
    out["rigid_plus_lag"] = {"A": np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, -1.0]]),
                             "B": np.array([[0.0], [1.0], [1.0]]),
                             "C": np.array([[1.0, 0.0, -1.0]]), "D": np.zeros((1, 1))}
    # split: exact rigid-body blocks decoupled from a remainder
    out["rigid_plus_ni_lag"] = {"A": np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 0.0],
                                               [0.0, 0.0, -1.0]]),
                                "B": np.array([[0.0], [1.0], [1.0]]),
                                "C": np.array([[1.0, 0.0, 1.0]]), "D": np.zeros((1, 1))}
    out["integrator_plus_ni_lag"] = {"A": np.array([[0.0, 0.0], [0.0, -1.0]]),
                                     "B": np.array([[1.0], [1.0]]),
                                     "C": np.array([[1.0, 1.0]]), "D": np.zeros((1, 1))}
    # 2/s - 1/(s + 1) is NI (the 1/s term dominates) but its remainder is not
    out["r1_hides_remainder"] = {"A": np.array([[0.0, 0.0], [0.0, -1.0]]),
                                 "B": np.array([[1.0], [1.0]]),
                                 "C": np.array([[2.0, -1.0]]), "D": np.zeros((1, 1))}
    # a velocity output 1/(s + 1) integrated by an appended state: 1/(s (s + 1))
    out["velocity_integrated"] = {"A": np.array([[-1.0, 0.0], [1.0, 0.0]]),
                                  "B": np.array([[1.0], [0.0]]),
                                  "C": np.array([[0.0, 1.0]]), "D": np.zeros((1, 1))}
    # masses 2^-10 .. 2^10, springs 2^26: badly scaled, exact
    out["chain_scaled_pow2"] = _chain([2.0 ** -10, 2.0 ** -3, 1.0, 2.0 ** 4, 2.0 ** 10],
                                      [2.0 ** 26] * 4, damping=2.0 ** -20)
    # two collocated actuators, random masses: the rounding of M^-1 B breaks the exact
    # MIMO collocation
    out["mimo_chain_random"] = _chain(rng.uniform(0.5, 2.0, 4), [3.0, 5.0, 2.0], at=(0, 3))
    rest = random_ni_plant(6, 2, rng=7, condition=1e2)
    rig = _rigid_mimo([[2.0, 1.0], [1.0, 1.0]])
    out["mimo_rigid_plus_ni"] = {
        "A": np.block([[rig["A"], np.zeros((4, 6))], [np.zeros((6, 4)), rest.A]]),
        "B": np.vstack([rig["B"], rest.B]), "C": np.hstack([rig["C"], rest.C]),
        "D": rest.D}
def _repair() -> dict[str, Arrays]:
    # tests/test_repair.py's cases (issue 24): G(0) asymmetry, a negative residue, integrated
    # velocity-output structures, a far-from-NI plant; their verdicts are judged by the oracle
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import test_repair as t

    out = {f"asym-1e-{k}": _plant_arrays(t.asymmetric(10.0**-k)) for k in (9, 8, 7, 6)}
    out["asym3-1e-7"] = _plant_arrays(t.asymmetric3(1e-7))
    out["negres-1e-4"] = _plant_arrays(t.negative_residue(1e-4))
    out["integrated-23"] = _plant_arrays(t.integrated_modal(0.01))
    # 133 modes 0.07 rad/s apart: with eta = 0.01 the neighbours' positive part masks the
    # negative residue (NI on a fine grid, certify inconclusive); eta = 0.07 violates by 0.4 %
    out["integrated-269-masked"] = _plant_arrays(t.integrated_modal(0.01, k=133))
    out["integrated-269"] = _plant_arrays(t.integrated_modal(0.07, k=133))
    out["far-0.5"] = _plant_arrays(t.negative_residue(0.5))
    return out


RECIPES: dict[str, Callable[[], dict[str, Arrays]]] = {
    "repair_cases": _repair,
    "refined_route": _refined_route,
    "pole_enclosure": _pole_enclosure,
    "frequency_cases": _frequency,
    "indefinite": _indefinite,
    "eigenpairs": _eigenpairs,
    "free_body": _free_body,
}


@cache
def arrays(name: str) -> dict[str, Arrays]:
    """The stored cases of ``tests/data/NAME.npz``: ``{case: {array name: array}}``."""
    out: dict[str, Arrays] = {}
    with np.load(DATA / f"{name}.npz") as f:
        for key in f.files:
            case, _, arr = key.rpartition("/")
            out.setdefault(case, {})[arr] = f[key]
    return out


def plant(name: str, case: str) -> Plant:
    """The stored plant ``case`` of ``tests/data/NAME.npz`` (its arrays ``A, B, C, D``)."""
    a = arrays(name)[case]
    return Plant(a["A"], a["B"], a["C"], a["D"], name=f"{name}/{case}")


def write(name: str, cases: dict[str, Arrays]) -> Path:
    """Store ``cases`` as ``tests/data/NAME.npz`` (uncompressed float64 bits)."""
    flat = {f"{case}/{k}": np.asarray(v) for case, d in cases.items() for k, v in d.items()}
    path = DATA / f"{name}.npz"
    np.savez(path, **flat)  # type: ignore[arg-type]
    return path


if __name__ == "__main__":
    for arg in sys.argv[1:]:
        print(write(arg, RECIPES[arg]()))
