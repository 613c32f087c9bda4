"""Named problems: collections registered under the ``msopt.problems`` entry-point group.

A collection is an object (usually a module) with ``available() -> list[str]``,
``load(name) -> Problem`` and ``describe(name) -> str``. The problems bundled with msopt
(the top-level ``problems`` package) are one such collection, declared in
``pyproject.toml``; another package adds its own by declaring, in its metadata,

.. code-block:: toml

    [project.entry-points."msopt.problems"]
    mine = "my_package.problems"

:func:`msopt.io.load_problem` and ``msopt problems`` look names up here, so the library
does not import the problem packages by name.
"""

from __future__ import annotations

from functools import lru_cache
from importlib.metadata import entry_points

__all__ = ["collections", "names", "load", "describe", "problem_file"]

GROUP = "msopt.problems"


@lru_cache(maxsize=1)
def collections() -> tuple:
    """The registered collections, in entry-point name order (deterministic).

    Returns
    -------
    tuple of (str, object)
        ``(entry-point name, collection)`` pairs.
    """
    eps = sorted(entry_points(group=GROUP), key=lambda ep: ep.name)
    return tuple((ep.name, ep.load()) for ep in eps)


def _index() -> dict:
    out = {}
    for _, coll in collections():
        for name in coll.available():
            out.setdefault(name, coll)  # the first collection that names it wins
    return out


def _collection(name: str):
    idx = _index()
    if name not in idx:
        raise ValueError(f"unknown problem {name!r}; registered: {', '.join(idx) or 'none'}")
    return idx[name]


def names() -> list[str]:
    """Every registered problem name (bundled first).

    Returns
    -------
    list of str
    """
    return list(_index())


def load(name: str):
    """Load a registered problem.

    Parameters
    ----------
    name : str
        A name of :func:`names`.

    Returns
    -------
    msopt.problem.Problem

    Raises
    ------
    ValueError
        The name is not registered.
    """
    return _collection(name).load(name)


def describe(name: str) -> str:
    """One-line description of a registered problem.

    Parameters
    ----------
    name : str
        A name of :func:`names`.

    Returns
    -------
    str
    """
    return _collection(name).describe(name)


def problem_file(name: str):
    """The problem file (``NAME.toml``) a collection ships beside a problem, if any.

    Parameters
    ----------
    name : str
        A registered problem name.

    Returns
    -------
    pathlib.Path or None
    """
    from pathlib import Path

    idx = _index()
    coll = idx.get(name)
    if coll is None:
        return None
    where = getattr(coll, "__file__", None)
    path = Path(where).with_name(f"{name}.toml") if where else None
    return path if path is not None and path.is_file() else None
