"""Ctrl-C (SIGINT) and SIGTERM, inside Ipopt and out.

CasADi catches the interrupt while Ipopt runs and ends the solve as if it had failed;
the fit would then go on with its next start and report a result. Around a solve,
:func:`ipopt_interruptible` replaces the SIGINT handler by one that only records the
request; the NLP's iteration callback (:func:`stop_callback`) then ends Ipopt at its
next iteration ("User_Requested_Stop") and the fit raises ``KeyboardInterrupt``, which
the command line turns into exit status 130. Outside a solve the usual handler is in
force, so Python code stops at once.
"""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager

import numpy as np

__all__ = ["ipopt_interruptible", "stop_callback", "requested", "Terminated",
           "install_handlers", "worker_handlers"]

_state = {"requested": False, "signum": None}


class Terminated(KeyboardInterrupt):
    """SIGTERM arrived: the process is asked to end (the command line exits with 143)."""


def _terminate(signum, frame):
    raise Terminated("SIGTERM")


def worker_handlers() -> None:
    """In a worker process of a pool: SIGTERM ends it at once (the parent terminates its
    workers when it is interrupted), whatever handler it inherited."""
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def install_handlers() -> None:
    """SIGINT raises ``KeyboardInterrupt`` and SIGTERM :class:`Terminated`, also in a
    process started with SIGINT ignored (in the background, under nohup or a batch
    system). No-op outside the main thread."""
    if threading.current_thread() is not threading.main_thread():
        return
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, _terminate)


def requested() -> bool:
    """Whether SIGINT arrived during the current solve."""
    return _state["requested"]


@contextmanager
def ipopt_interruptible():
    """Record SIGINT and SIGTERM instead of raising while Ipopt runs; raise
    KeyboardInterrupt (or :class:`Terminated`) after it returns if one arrived. No-op
    outside the main thread (signals go there only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _state["requested"] = False
    # SIGTERM only where install_handlers made it an exception: a pool's worker keeps the
    # default, so that its parent can end it at once
    sigs = [signal.SIGINT] + ([signal.SIGTERM] if signal.getsignal(signal.SIGTERM)
                              is _terminate else [])
    previous = {sig: signal.getsignal(sig) for sig in sigs}

    def handler(signum, frame):
        _state["requested"] = True
        _state["signum"] = signum

    for sig in previous:
        signal.signal(sig, handler)
    try:
        yield
    finally:
        for sig, h in previous.items():
            signal.signal(sig, h)
    if _state["requested"]:
        _state["requested"] = False
        if _state["signum"] == signal.SIGTERM:
            raise Terminated("SIGTERM during the NLP solve")
        raise KeyboardInterrupt("interrupted during the NLP solve")


def stop_callback(n_x: int, n_g: int, n_p: int = 0):
    """An Ipopt iteration callback that stops the solve once SIGINT was recorded (it
    reads nothing of the iterate: the buffers are not copied).

    CasADi calls an iteration callback with every output of ``nlpsol``; its inputs'
    sizes must match the NLP's, so they are given here.

    Parameters
    ----------
    n_x : int
        Number of NLP variables (the size of ``x`` and ``lam_x``).
    n_g : int
        Number of NLP constraints (the size of ``g`` and ``lam_g``).
    n_p : int, optional
        Number of NLP parameters (the size of ``p`` and ``lam_p``). Default 0.

    Returns
    -------
    casadi.Callback
        For the solver option ``iteration_callback``; it returns 1 (stop) once SIGINT
        was recorded by :func:`ipopt_interruptible`, else 0.
    """
    import casadi as ca

    class StopCallback(ca.Callback):
        def __init__(self):
            ca.Callback.__init__(self)
            self.construct("msopt_stop", {})

        def get_n_in(self):
            return ca.nlpsol_n_out()

        def get_n_out(self):
            return 1

        def get_name_in(self, i):
            return ca.nlpsol_out(i)

        def get_name_out(self, i):
            return "ret"

        def get_sparsity_in(self, i):
            name = ca.nlpsol_out(i)
            if name == "f":
                return ca.Sparsity.scalar()
            if name in ("x", "lam_x"):
                return ca.Sparsity.dense(n_x)
            if name in ("g", "lam_g"):
                return ca.Sparsity.dense(n_g)
            if name in ("p", "lam_p"):
                return ca.Sparsity.dense(n_p)
            return ca.Sparsity(0, 0)

        def has_eval_buffer(self):
            return True

        def eval_buffer(self, arg, res):
            np.frombuffer(res[0], dtype=np.float64)[0] = 1.0 if _state["requested"] else 0.0
            return 0

    return StopCallback()
