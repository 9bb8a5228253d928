"""``enforce_ni`` on random NI plants made slightly non-NI: whatever it returns is sound.

Each draw is an NI modal plant (``random_ni_plant``, modal coordinates) with its sensors
rescaled by ``1 + eps`` (MIMO: a skew ``G(0)`` and skew resonant residues) or one residue
flipped or shrunk. Whatever the repair does, it must hold up: a ``repaired`` plant is ``ni`` by
the checker with ``verify()`` passing, and its change bound is at least ``||dG(jw)||_2`` by the
50-digit oracle at the frequencies where the float change is largest; a refusal gives its
reason; nothing raises. No verdict is expected of the draw itself, so the test is the same on
every BLAS.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import oracle  # tests/oracle.py
import pytest

from nicert import NICertificate, Plant
from nicert.models.families import random_ni_plant
from nicert.ni.repair import enforce_ni
from nicert.ni.violation import sample_grid


def _draw(seed: int) -> Plant:
    rng = np.random.default_rng(seed)
    m = (1, 2, 3)[seed % 3]
    p = random_ni_plant(8, m, rng=seed, damping=(1e-3, 1e-1), decades=(1, 3, 5)[seed % 3],
                        condition=None)
    eps = 10.0 ** rng.uniform(-8, -3)
    if m > 1 and seed % 2:
        return Plant(p.A, p.B, np.diag(1 + eps * rng.standard_normal(m)) @ p.C, p.D)
    C = p.C.copy()
    C[:, 0] *= -1 if seed % 4 == 0 else 1 - 50 * eps
    return Plant(p.A, p.B, C, p.D)


@pytest.mark.parametrize("seed", [0, 1, 5, 8, 12, 13, 16, 17, 20, 23, 28])
def test_whatever_the_repair_returns_is_sound(seed: int,
                                              check_ni: Callable[[NICertificate], None]) -> None:
    p = _draw(seed)
    rep = enforce_ni(p)
    assert rep.status in ("unchanged", "repaired", "refused", "failed")
    if rep.status == "refused" or rep.status == "failed":
        assert rep.reason and rep.plant is None
        return
    assert rep.plant is not None and rep.certificate is not None and rep.change is not None
    check_ni(rep.certificate)
    if rep.status == "unchanged":
        assert rep.plant is p
        return
    w = np.union1d(sample_grid(p, points=400, per_pole=21),
                   sample_grid(rep.plant, points=400, per_pole=21))
    d = np.linalg.norm(rep.plant.freqresp(w) - p.freqresp(w), 2, axis=(1, 2))
    for x in w[np.argsort(d)[-6:]]:
        Gn = oracle.freqresp(rep.plant.A, rep.plant.B, rep.plant.C, rep.plant.D, float(x), 50)
        Go = oracle.freqresp(p.A, p.B, p.C, p.D, float(x), 50)
        dG = np.array([[complex(Gn[i, j] - Go[i, j]) for j in range(p.n_io)]
                       for i in range(p.n_io)])
        assert rep.change.value * rep.change.scale >= float(np.linalg.norm(dG, 2)) * (1 - 1e-9)
    assert rep.change.value <= 0.1 and rep.change.ratio >= 1.0 - 1e-9
