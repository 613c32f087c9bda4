"""The docstrings: their examples run and print what they show, they name every
parameter of the public API, and they cite no document outside the repository."""

import doctest
import functools
import importlib
import inspect
import pathlib
import pkgutil

import pytest

import msopt

MODULES = sorted(m.name for m in pkgutil.walk_packages(msopt.__path__, "msopt.")
                 if m.name != "msopt.__main__")  # __main__ runs the command line


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    res = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert res.failed == 0, f"{res.failed} of {res.attempted} examples failed in {name}"


def test_the_examples_exist():
    counts = {name: doctest.testmod(importlib.import_module(name)).attempted
              for name in MODULES}
    assert sum(counts.values()) >= 8, counts


# --- every parameter of the public API is documented ----------------------------------

_PARAMETER_SECTIONS = ("Parameters", "Other Parameters")
_SKIPPED = ("msopt.cli",)  # the command line documents its flags with argparse


def documented_parameters(doc: str | None) -> set[str]:
    """The names the numpydoc ``Parameters`` and ``Other Parameters`` sections of
    ``doc`` list: the text before `` : `` of each unindented line (or the whole line),
    split at commas, stars dropped (``a, b : float``, ``**changes``)."""
    lines = inspect.cleandoc(doc or "").splitlines()
    names, inside = set(), False
    for i, line in enumerate(lines):
        text = line.strip()
        under = lines[i + 1].strip() if i + 1 < len(lines) else ""
        if text and under and set(under) == {"-"} and not line[0].isspace():
            inside = text in _PARAMETER_SECTIONS  # a section header
            continue
        if not inside or not text or line[0].isspace() or set(text) == {"-"}:
            continue
        head = text.split(" :", 1)[0] if " :" in text else text
        names.update(n.strip().lstrip("*") for n in head.split(","))
    return names


def _parameters(obj, *, bound: bool = False) -> list[str]:
    """Parameter names of ``obj``'s signature, the first (self or cls) dropped when
    ``bound``; none when it has no signature (e.g. a C constructor)."""
    try:
        params = list(inspect.signature(obj).parameters)
    except (TypeError, ValueError):
        return []
    return params[1:] if bound else params


def _own_methods(cls):
    """(name, parameters) of the public methods ``cls`` defines itself that take
    parameters, overrides of a base from outside msopt aside (the base documents them)."""
    foreign = {n for base in cls.__mro__[1:]
               if not base.__module__.startswith("msopt") for n in vars(base)}
    for name, attr in vars(cls).items():
        if name.startswith("_") or name in foreign:
            continue
        if isinstance(attr, staticmethod | classmethod):
            params = _parameters(getattr(cls, name))  # cls already bound
        elif inspect.isfunction(inspect.unwrap(attr)):
            params = _parameters(attr, bound=True)
        else:
            continue  # properties, class attributes
        if params:
            yield name, params


@functools.cache
def _public_objects() -> dict[str, list]:
    """Every function and class some module of the package lists in ``__all__``, under
    the module that defines it (re-exports counted once)."""
    found = {}
    for name in MODULES:
        if name in _SKIPPED:
            continue
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", []):
            obj = getattr(module, attr, None)
            if (inspect.isclass(obj) or inspect.isfunction(inspect.unwrap(obj))) \
                    and getattr(obj, "__module__", "").startswith("msopt"):
                found[id(obj)] = obj
    by_module = {}
    for obj in found.values():
        by_module.setdefault(obj.__module__, []).append(obj)
    return by_module


def undocumented_parameters(name: str) -> list[str]:
    """``module.object: parameter`` for every parameter of module ``name``'s public API
    that its docstring does not list."""
    missing = []

    def check(label, doc, params):
        have = documented_parameters(doc)
        missing.extend(f"{label}: {p}" for p in params if p not in have)

    for obj in sorted(_public_objects().get(name, []), key=lambda o: o.__qualname__):
        label = f"{name}.{obj.__qualname__}"
        if inspect.isclass(obj):
            check(label, obj.__doc__, _parameters(obj))
            for meth, params in _own_methods(obj):
                check(f"{label}.{meth}", getattr(obj, meth).__doc__, params)
        else:
            check(label, obj.__doc__, _parameters(obj))
    return missing


@pytest.mark.parametrize("name", [m for m in MODULES if m not in _SKIPPED])
def test_public_api_documents_every_parameter(name):
    """The numpydoc Parameters section names every parameter of the public API.

    The public API: every function and class that some module of the package lists
    in its ``__all__`` (private modules too: their ``__all__`` is what the rest of the
    package uses), checked once, in the module that defines it; ``msopt.cli`` aside. A
    function's parameters go in its docstring; a class's constructor parameters
    (dataclass fields) in the class docstring; and each public method the class
    defines itself (no leading underscore, parameters beyond self/cls, not an override
    of a base class from outside msopt) in the method's docstring. A class whose
    constructor has no signature (a subclass of ``dict`` such as ``FitResult``) is
    checked for its methods only. ``a, b : float`` names both; ``*args`` and
    ``**changes`` are named without their stars. ``Other Parameters`` counts as well.
    """
    missing = undocumented_parameters(name)
    if missing:
        pytest.fail(f"{len(missing)} undocumented parameter(s) in {name}:\n"
                    + "\n".join(missing), pytrace=False)


_OUTSIDE = ("DESIGN",)  # case-sensitive: DESIGN.md, "DESIGN section ..."
_OUTSIDE_ANY_CASE = ("design section",)
_PACKAGE = pathlib.Path(msopt.__file__).parent


@pytest.mark.parametrize("path", sorted(_PACKAGE.rglob("*.py")),
                         ids=lambda p: p.relative_to(_PACKAGE.parent).as_posix())
def test_sources_cite_no_document_outside_the_repository(path):
    """Docstrings and comments point to the paper, the README or the code, never to a
    design document users do not have."""
    rel = path.relative_to(_PACKAGE.parent).as_posix()
    lines = path.read_text(encoding="utf-8").splitlines()
    found = [f"{rel}:{i}: {line.strip()}" for i, line in enumerate(lines, 1)
             if any(s in line for s in _OUTSIDE)
             or any(s in line.lower() for s in _OUTSIDE_ANY_CASE)]
    if found:
        pytest.fail(f"{len(found)} citation(s) of a document outside the repository:\n"
                    + "\n".join(found), pytrace=False)


def test_documented_parameters_reads_numpydoc():
    doc = """Summary.

    Parameters
    ----------
    a, b : float
        Two numbers; ``c : int`` in a description is no parameter.
    *args
    **changes : dict
        Fields to replace.

    Returns
    -------
    x : float
    """
    assert documented_parameters(doc) == {"a", "b", "args", "changes"}
    assert documented_parameters("No sections.") == set()
