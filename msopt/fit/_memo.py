"""A small in-process memory of the deterministic stages of a fit, keyed by content.

A sweep fits the same table several times with the same warm start: ``msopt compare``
runs the free fit and the flutter-preserving fit at each m, and the preserving fit
starts from the same ALS warm start and the same projection without its constraints as
the free fit (:func:`msopt.fit.nlp._projected_constrained`). Both stages are
deterministic functions of their inputs, so the second fit takes the first one's
results instead of computing them again: the same numbers, bit for bit.

The key is a digest of every input array's bytes (with its dtype and shape) and of the
other inputs' ``repr``; only the last :data:`SIZE` results are kept.
"""

from __future__ import annotations

import dataclasses
import hashlib
import threading
from collections import OrderedDict

import numpy as np

__all__ = ["key", "recall", "clear"]

SIZE = 8  # results kept (oldest dropped first)

_store: OrderedDict = OrderedDict()
_lock = threading.Lock()  # fits on a thread pool share the memory


def _feed(h, value) -> None:
    """Add one input to the digest ``h``: arrays by dtype, shape and bytes, dataclasses
    field by field, sequences item by item, anything else by its ``repr``."""
    if isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        h.update(type(value).__name__.encode())
        for f in dataclasses.fields(value):
            _feed(h, getattr(value, f.name))
    elif isinstance(value, tuple | list):
        h.update(b"(")
        for v in value:
            _feed(h, v)
        h.update(b")")
    else:
        h.update(repr(value).encode())
    h.update(b";")


def key(*parts) -> bytes:
    """The digest of the inputs of a stage.

    Parameters
    ----------
    *parts
        Arrays (by dtype, shape and bytes), dataclasses (field by field), tuples and
        lists (item by item), anything else by its ``repr``.

    Returns
    -------
    bytes
        A 20-byte BLAKE2b digest: equal inputs give equal keys.
    """
    h = hashlib.blake2b(digest_size=20)
    for p in parts:
        _feed(h, p)
    return h.digest()


def recall(stage: str, k: bytes, compute):
    """The stored result of a stage for these inputs, else a new one (then stored).

    Parameters
    ----------
    stage : str
        The stage's name (results of different stages never mix).
    k : bytes
        The digest of the stage's inputs (:func:`key`).
    compute : callable
        Called without arguments when nothing is stored under ``(stage, k)``; its
        result is stored and returned.

    Returns
    -------
    object
        The stored or new result (the same object for every call with the same key:
        callers must not change it).
    """
    full = (stage, k)
    with _lock:
        if full in _store:
            _store.move_to_end(full)
            return _store[full]
    out = compute()  # outside the lock: two threads may compute the same result once each
    with _lock:
        _store[full] = out
        while len(_store) > SIZE:
            _store.popitem(last=False)
    return out


def clear() -> None:
    """Forget every stored result (e.g. to time a fit from scratch)."""
    with _lock:
        _store.clear()
