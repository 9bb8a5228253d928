"""How worker processes start, and how they end with the process that owns them.

**Start.** A worker is forked from the calling process only while that process runs a
single thread (counted by the kernel in ``/proc/self/task``, so native thread pools count:
:func:`fork_safe`), and otherwise from a fork server. A fork of a single-threaded process
is the one fork that cannot inherit a lock held by another thread or a thread pool whose
threads are gone; it starts a worker in about 10 ms with every import and cache of the
caller. A fork from a multi-threaded process is what hung before: after an SDP has run
(the ``auto`` pilot certifies members in the calling process), Clarabel's ``rayon`` thread
pool exists; a forked child inherits the pool's bookkeeping but not its threads, and its
first parallel factorization waits forever for threads that are not there (observed:
workers at 0 % CPU in ``rayon_core::latch::LockLatch::wait_and_reset`` under
``CLARABEL.solve_via_data``, forked from pebble's pool-manager thread). Such a process,
and pebble's pool-manager thread (which replaces killed workers while the pool's threads
run), start workers through a ``forkserver`` instead: a fresh interpreter, started once
per calling process, imports :mod:`nicert.batch.worker_boot` (one BLAS / OpenMP / rayon
thread, numpy, scipy, nicert, pebble) and forks every worker from its single thread
(:class:`StartContext`; ``spawn`` where the platform has no ``forkserver``).

**End.** :func:`init_worker` (the pool initializer) makes each worker die with its owner:

* ``SIGTERM`` gets its default action back (pebble's handler is Python code, which never
  runs while the worker waits inside compiled code: such workers ignored ``SIGTERM``);
* ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` (Linux): killed when its parent (the owner, or the
  fork server, which exits as soon as the owning process is gone) exits;
* a daemon thread watches the owning process itself (a ``pidfd``, or polling where there
  is none) and kills the worker when it ends, whatever the worker is doing.
"""

from __future__ import annotations

import contextlib
import ctypes
import multiprocessing
import os
import select
import signal
import threading
import time
import warnings
from multiprocessing import context as _mpc
from typing import Any

__all__ = ["SINGLE_THREAD_ENV", "StartContext", "fork_safe", "init_worker", "mp_context",
           "quiet"]

#: Environment variables that cap BLAS / OpenMP / rayon threads (set in every worker).
SINGLE_THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "VECLIB_MAXIMUM_THREADS": "1",
    "NUMEXPR_NUM_THREADS": "1",
    "RAYON_NUM_THREADS": "1",
}

#: Module the fork server imports before it forks any worker.
BOOT_MODULE = "nicert.batch.worker_boot"

_PR_SET_PDEATHSIG = 1
_LOCK = threading.Lock()
#: Seconds between two looks at the owner where no ``pidfd`` can be waited on.
POLL_S = 0.5


def fork_safe() -> bool:
    """Whether this process may be forked now: it runs exactly one thread.

    Counted by the kernel (``/proc/self/task``), so the threads of native pools (BLAS,
    OpenMP, Clarabel's ``rayon``) count as well as Python's; ``False`` where that cannot
    be read (not Linux).
    """
    if "fork" not in multiprocessing.get_all_start_methods():
        return False  # pragma: no cover - not POSIX
    try:
        return len(os.listdir("/proc/self/task")) == 1
    except OSError:  # pragma: no cover - no procfs
        return False


def _ensure_server() -> None:
    """Start the fork server (once per process), preloading :data:`BOOT_MODULE`, with
    :data:`SINGLE_THREAD_ENV` in its environment: its thread pools have one thread from the
    start."""
    from multiprocessing import forkserver

    forkserver.set_forkserver_preload([BOOT_MODULE])
    with _LOCK:  # the server inherits this environment: set it while the server starts
        saved = {k: os.environ.get(k) for k in SINGLE_THREAD_ENV}
        os.environ.update(SINGLE_THREAD_ENV)
        try:
            forkserver.ensure_running()
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v


if hasattr(_mpc, "ForkServerContext"):
    class StartContext(_mpc.ForkServerContext):
        """The ``forkserver`` context, except that a worker started while this process
        runs one thread (:func:`fork_safe`) is forked from it directly.

        Pipes and locks are the ``forkserver`` context's (both kinds of worker can use
        them); the choice is made for each worker, when it is started.
        """

        def Process(self, *args: Any, **kwargs: Any) -> Any:  # type: ignore[override]
            """A worker process: forked from here when :func:`fork_safe`, else from the
            fork server (started first if need be).

            Parameters
            ----------
            *args, **kwargs
                As for :class:`multiprocessing.Process`.
            """
            if fork_safe():
                return _mpc.ForkProcess(*args, **kwargs)
            _ensure_server()
            return _mpc.ForkServerProcess(*args, **kwargs)
else:  # pragma: no cover - not POSIX
    StartContext = None  # type: ignore[assignment, misc]


def mp_context() -> Any:
    """The context workers start from: a :class:`StartContext`, else ``spawn``.

    The fork server is started here (once per process) unless this process could fork its
    workers itself (:func:`fork_safe`); then it starts only if a worker is started later
    from a thread (pebble replaces killed workers from its pool-manager thread). Workers
    started from the fork server (or by ``spawn``) re-import the calling script: scripts
    that start workers need the usual ``if __name__ == "__main__":`` guard (``python -m``
    entry points and ``python -c`` do not).
    """
    if StartContext is None:  # pragma: no cover - not POSIX
        return multiprocessing.get_context("spawn")
    if not fork_safe():
        _ensure_server()
    return StartContext()


def _kill_self() -> None:
    os.kill(os.getpid(), signal.SIGKILL)


def _watch_pidfd(fd: int) -> None:
    select.select([fd], [], [])  # readable once the process has ended
    _kill_self()


def _watch_poll(owner: int, parent: int) -> None:
    while True:
        time.sleep(POLL_S)
        if os.getppid() != parent:
            _kill_self()
        try:
            os.kill(owner, 0)
        except ProcessLookupError:
            _kill_self()
        except PermissionError:  # pragma: no cover - a pid reused by another user
            _kill_self()


def _set_pdeathsig() -> None:
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass


def watch_owner(owner: int) -> None:
    """Kill this process when process ``owner`` ends (a daemon thread; returns at once).

    Parameters
    ----------
    owner : int
        Process id to outlive by no more than a moment.
    """
    try:
        fd = os.pidfd_open(owner)
    except ProcessLookupError:
        _kill_self()
        return
    except (AttributeError, OSError):  # no pidfd: poll
        threading.Thread(target=_watch_poll, args=(owner, os.getppid()), daemon=True,
                         name="nicert-owner-watch").start()
        return
    threading.Thread(target=_watch_pidfd, args=(fd,), daemon=True,
                     name="nicert-owner-watch").start()


def init_worker(owner: int) -> None:
    """Worker start-up: one BLAS / OpenMP thread, no warnings, die with ``owner``.

    Parameters
    ----------
    owner : int
        Process id of the process that owns the pool.
    """
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if hasattr(signal, "SIGHUP"):  # a worker forked from the CLI had its handler
        signal.signal(signal.SIGHUP, signal.SIG_DFL)
    _set_pdeathsig()
    watch_owner(owner)
    os.environ.update(SINGLE_THREAD_ENV)
    warnings.simplefilter("ignore")  # rows carry the outcome; stderr is the user's terminal
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - optional
        return
    threadpool_limits(limits=1)


def quiet() -> contextlib.AbstractContextManager[Any]:
    """Warnings off while a chunk is certified in this process's main thread.

    Certifiers warn (scipy's ``LinAlgWarning`` on a singular ``A``, a non-minimal
    realization); in a batch the row carries the outcome, and a raw warning on the user's
    terminal says nothing about which member raised it. ``warnings.catch_warnings`` changes
    process-wide state, so other threads (Dask worker threads) leave the filters alone.
    """
    if threading.current_thread() is not threading.main_thread():
        return contextlib.nullcontext()
    cm = warnings.catch_warnings()

    @contextlib.contextmanager
    def _ignore() -> Any:
        with cm:
            warnings.simplefilter("ignore")
            yield

    return _ignore()
