"""Cached tables of the panel-method problems: load the .npz, or build it when absent."""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from pathlib import Path

from msopt.constraints import Constraints

__all__ = ["load_cached", "rebuild_main"]


def load_cached(path: Path, build, constraints: Constraints | None = None):
    """The problem from its cache ``path`` (written by :func:`rebuild_main`), else
    ``build()``, with the problem's recommended ``constraints`` (default ``Constraints()``)."""
    from msopt.io import read_npz

    constraints = constraints if constraints is not None else Constraints()
    if not path.is_file():
        return replace(build(), constraints=constraints)
    return replace(read_npz(path), constraints=constraints)


def rebuild_main(path: Path, build, argv=None) -> None:
    """``python -m problems.<module> --rebuild``: write ``build()`` to ``path``."""
    from msopt.io import write_npz

    argv = sys.argv[1:] if argv is None else argv
    if "--rebuild" not in argv:
        print(f"usage: python -m problems.<module> --rebuild   (writes {path.name})")
        return
    t = time.perf_counter()
    write_npz(path, build())
    print(f"wrote {path} in {time.perf_counter() - t:.1f} s")
