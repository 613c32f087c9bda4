"""Bundled benchmark problems: data plus a short builder each.

Every module has a docstring naming its sources and a ``load()`` returning a
:class:`msopt.aero.Problem`.
"""

from __future__ import annotations

import importlib

__all__ = ["available", "load", "describe"]

_PROBLEMS = {
    "typical_section": ("problems.typical_section", "load"),
    "typical_section_flap": ("problems.typical_section", "load_flap"),
    "ha145b": ("problems.ha145b", "load"),
    "goland": ("problems.goland", "load"),
    "goland_dlm": ("problems.goland", "load_dlm"),
    "roll_wing": ("problems.roll_wing", "load"),
    "fighter": ("problems.fighter", "load"),
    "transport": ("problems.transport", "load"),
}


def available() -> list[str]:
    """Names of the bundled problems."""
    return list(_PROBLEMS)


def load(name: str):
    """Load a bundled problem by name."""
    if name not in _PROBLEMS:
        raise ValueError(f"unknown bundled problem {name!r}; available: {', '.join(_PROBLEMS)}")
    module, func = _PROBLEMS[name]
    return getattr(importlib.import_module(module), func)()


def describe(name: str) -> str:
    """One-line description of a bundled problem."""
    return load(name).description
