"""Private copy of the naive baseline, used only if :mod:`nicert.lemma.naive` is missing.

One fresh cvxpy problem per plant: ``Y >> eps I``, ``A Y + Y A^T << 0``, ``B + A Y C^T == 0``,
solved by Clarabel, then re-checked by :func:`nicert.check_lemma`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from nicert import Plant, check_lemma


@dataclass(frozen=True)
class NaiveResult:
    Y: np.ndarray | None
    solver_status: str
    verified: bool


def naive_certify(plant: Plant, *, eps: float = 1e-6) -> NaiveResult:
    import cvxpy as cp

    A, B, C = plant.A, plant.B, plant.C
    n = plant.n_states
    Y = cp.Variable((n, n), symmetric=True)
    problem = cp.Problem(cp.Minimize(0), [Y >> eps * np.eye(n), A @ Y + Y @ A.T << 0,
                                          B + A @ Y @ C.T == 0])
    try:
        problem.solve(solver=cp.CLARABEL)
    except Exception:  # the solver boundary
        return NaiveResult(None, "solver_error", False)
    if Y.value is None:
        return NaiveResult(None, str(problem.status), False)
    Yv = np.array(Y.value, dtype=float)
    return NaiveResult(Yv, str(problem.status), check_lemma(plant, Yv).report.passed)
