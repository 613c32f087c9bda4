"""Ctrl-C (SIGINT) inside Ipopt.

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

__all__ = ["ipopt_interruptible", "stop_callback", "requested"]

_state = {"requested": False}


def requested() -> bool:
    """Whether SIGINT arrived during the current solve."""
    return _state["requested"]


@contextmanager
def ipopt_interruptible():
    """Record SIGINT instead of raising while Ipopt runs; raise KeyboardInterrupt after it
    returns if one arrived. No-op outside the main thread (signals go there only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _state["requested"] = False
    previous = signal.getsignal(signal.SIGINT)

    def handler(signum, frame):
        _state["requested"] = True

    signal.signal(signal.SIGINT, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if _state["requested"]:
        _state["requested"] = False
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
