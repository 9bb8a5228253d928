"""Spring-mass chains in physical coordinates, the mechanical test plants of several suites."""

from __future__ import annotations

import numpy as np

import nicert


def chain(N: int, *, ends: str = "grounded", damping: str = "none", seed: int = 0,
          inputs: int = 1, sensor_shift: int = 0) -> nicert.Plant:
    """``N`` masses in a line (1 +- 10 %), force and position at the same mass(es)."""
    rng = np.random.default_rng(seed)
    mass = rng.uniform(0.9, 1.1, N)
    k = rng.uniform(0.9, 1.1, N + 1)
    if ends in ("free", "free-free"):
        k[-1] = 0.0
    if ends == "free-free":
        k[0] = 0.0
    K = np.diag(k[:-1] + k[1:]) - np.diag(k[1:-1], 1) - np.diag(k[1:-1], -1)
    if damping == "none":
        Dd = np.zeros((N, N))
    elif damping == "proportional":
        Dd = 1e-3 * (K + np.diag(mass))
    elif damping == "negative":
        Dd = -1e-3 * np.eye(N)
    else:
        c = rng.uniform(0.0, 0.05, N + 1) * (rng.random(N + 1) < 0.3)
        c[N // 2] = 0.02  # at least one damper
        Dd = np.diag(c[:-1] + c[1:]) - np.diag(c[1:-1], 1) - np.diag(c[1:-1], -1)
    F = np.zeros((N, inputs))
    rows = rng.choice(N, inputs, replace=False)
    F[rows, np.arange(inputs)] = 1.0
    S = np.roll(F, sensor_shift, axis=0)  # sensors elsewhere: not collocated
    Mi = np.diag(1.0 / mass)
    A = np.block([[np.zeros((N, N)), np.eye(N)], [-Mi @ K, -Mi @ Dd]])
    B = np.vstack([np.zeros((N, inputs)), Mi @ F])
    C = np.hstack([S.T, np.zeros((inputs, N))])
    return nicert.Plant(A, B, C)
