"""Imported by the batch's fork server before it forks any worker (see
:mod:`nicert.batch.worker`); not meant to be imported anywhere else.

The fork server starts with one BLAS / OpenMP / rayon thread in its environment
(:func:`nicert.batch.worker.mp_context`); this module loads what every worker needs, so a
forked worker starts with numpy, scipy, nicert, pebble's worker loop and threadpoolctl
already imported: a worker then costs a fork (about 50 ms of CPU), not imports.

Left out on purpose: cvxpy (the SDP route, about 0.4-0.6 s to import: most of the
server's start-up, which a run with workers started in the call waits for, and most
families never reach an SDP). A worker that needs it imports it once, on its first SDP.

Last, :func:`gc.freeze` moves every object imported so far out of the collector's reach:
a worker's garbage collections then do not touch (and copy) the pages it shares with the
server.
"""

from __future__ import annotations

import gc

import numpy  # noqa: F401
import pebble  # noqa: F401  (unpickled by every worker: its task loop lives there)
import scipy.linalg  # noqa: F401
import threadpoolctl  # noqa: F401  (init_worker limits each worker's BLAS threads with it)

import nicert.batch.member
import nicert.batch.wire
import nicert.ni.pipeline  # noqa: F401

gc.freeze()
