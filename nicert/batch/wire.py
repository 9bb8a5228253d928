"""How a chunk of members travels to a worker: stacked arrays in one pickle.

Pickling a list of :class:`~nicert.batch.modelsets.Member` objects costs about 80 µs a member
(every plant's four small arrays are pickled one by one), which is a third of what
certifying a plant with ten states costs: the calling process would spend its time
serializing instead of the workers certifying. :func:`encode` stacks the matrices of
same-size plants into one array each (a few µs a member), :func:`decode` rebuilds the
plants from views of those arrays. The plants were validated when they were built, so the
rebuilt ones skip :class:`~nicert.models.plant.Plant`'s validation (their data are bit-for-bit the
same: the rows' ``plant_hash`` is computed from them).
"""

from __future__ import annotations

import pickle
from collections.abc import Sequence
from typing import Any

import numpy as np

from nicert.batch.modelsets import Member
from nicert.models.plant import Plant

__all__ = ["decode", "encode"]


def encode(members: Sequence[Member]) -> bytes:
    """One pickle of ``members``: per plant size, stacked ``A``, ``B``, ``C``, ``D``.

    Parameters
    ----------
    members : sequence of Member
    """
    groups: dict[tuple[int, int], list[int]] = {}
    for i, m in enumerate(members):
        if m.plant is not None:
            groups.setdefault((m.plant.n_states, m.plant.n_io), []).append(i)
    stacks = []
    for idx in groups.values():
        plants = [members[i].plant for i in idx]
        stacks.append((idx, *(np.stack([getattr(p, k) for p in plants])
                              for k in ("A", "B", "C", "D")),
                       [p.name for p in plants if p is not None]))
    meta = [(m.id, m.params, m.error, m.source) for m in members]
    return pickle.dumps((meta, stacks), protocol=pickle.HIGHEST_PROTOCOL)


def decode(payload: bytes) -> list[Member]:
    """The members :func:`encode` packed.

    Parameters
    ----------
    payload : bytes
    """
    meta, stacks = pickle.loads(payload)
    plants: list[Plant | None] = [None] * len(meta)
    for idx, A, B, C, D, names in stacks:
        for j, i in enumerate(idx):
            plants[i] = Plant._trusted(A[j], B[j], C[j], D[j], names[j])
    return [Member(mid, plants[i], params=params, error=error, source=source)
            for i, (mid, params, error, source) in enumerate(meta)]


def run_encoded(payload: bytes, opts: Any, stacked: bool = True) -> list[Any]:
    """:func:`~nicert.batch.member.run_chunk` on an encoded chunk (runs in a worker).

    Parameters
    ----------
    payload : bytes
        From :func:`encode`.
    opts : Opts
    stacked : bool
        Try the chunk-level certifier first.
    """
    from nicert.batch.member import run_chunk

    return run_chunk(decode(payload), opts, stacked=stacked)
