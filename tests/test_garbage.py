"""A certification leaves no frame -> exception -> frame cycles behind.

Routes that fail raise their expected exceptions (``MechanicalFailure`` for every plant
without the mechanical pattern); a failure kept as a value with its traceback holds the
frames, and through them the member's arrays, until the cyclic collector runs. In a stack
of members that is garbage per member; the test counts the frames and tracebacks the
collector finds after ``certify_many`` and ``certify``.
"""
from __future__ import annotations

import gc
import types
from collections.abc import Callable, Iterator

import pytest

import nicert
from nicert.models.families import random_ni_plant, random_non_ni_plant


@pytest.fixture
def saved_garbage() -> Iterator[list[object]]:
    gc.collect()
    was = gc.isenabled()
    gc.disable()
    gc.set_debug(gc.DEBUG_SAVEALL)
    try:
        yield gc.garbage
    finally:
        gc.set_debug(0)
        gc.garbage.clear()
        if was:
            gc.enable()


def _plants() -> list[nicert.Plant]:
    ni = [random_ni_plant(6, 1, rng=300 + i) for i in range(6)]
    bad = [random_non_ni_plant(6, 1, rng=400 + i, reason="negative_residue")[0]
           for i in range(3)]
    return ni + bad


@pytest.mark.parametrize("run", [nicert.certify_many,
                                 lambda ps: [nicert.certify(p) for p in ps]],
                         ids=["certify_many", "certify"])
def test_no_frame_cycles(saved_garbage: list[object],
                         run: Callable[[list[nicert.Plant]], object]) -> None:
    out = run(_plants())
    assert out  # the work ran
    del out
    gc.collect()
    frames = [o for o in saved_garbage if isinstance(o, (types.FrameType, types.TracebackType))]
    names = sorted({f.f_code.co_name for f in frames if isinstance(f, types.FrameType)})
    assert not frames, f"{len(frames)} frames/tracebacks in cycles, from {names}"
