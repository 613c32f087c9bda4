"""The examples in the docstrings run and print what they show."""

import doctest
import importlib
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


def test_public_functions_document_their_parameters():
    """Every public function of the package (in a module's ``__all__``, with arguments)
    has a numpydoc Parameters section."""
    import inspect

    missing = []
    for name in MODULES:
        if "._" in name or name == "msopt.cli":
            continue
        module = importlib.import_module(name)
        for attr in getattr(module, "__all__", []):
            obj = getattr(module, attr, None)
            if (inspect.isfunction(obj) and obj.__module__ == name
                    and inspect.signature(obj).parameters
                    and "Parameters\n" not in (obj.__doc__ or "")):
                missing.append(f"{name}.{attr}")
    assert not missing, missing
