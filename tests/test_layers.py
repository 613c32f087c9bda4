"""The package's structure: modules import one way (no module imports a module that
imports it back, directly or around a circle) and its functions stay small."""

import ast
import pathlib

import pytest

import msopt

ROOT = pathlib.Path(msopt.__file__).parent
LONGEST = 100  # lines of a function or method, its docstring included


def _modules() -> dict:
    """Dotted name -> source path of every module of the package."""
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: pathlib.Path) -> set:
    """The package modules that ``name`` imports anywhere in its source (module level,
    inside functions and under ``TYPE_CHECKING`` alike).

    ``from p import x`` names module ``p.x`` when that is a module, else ``p``; importing
    ``a.b.c`` also runs the ``__init__`` of each package above it (``a.b``), except the
    packages that hold the importer (already running) and the top-level ``msopt``, whose
    ``__init__`` only gathers the public names and is imported by no module of the
    package.
    """
    is_pkg = path.name == "__init__.py"
    package = name if is_pkg else name.rpartition(".")[0]
    targets = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            subs = [f"{mod}.{a.name}" for a in node.names if f"{mod}.{a.name}" in MODULES]
            targets.update(subs)
            if len(subs) < len(node.names):
                targets.add(mod)
    out = set()
    own = {".".join(name.split(".")[:i]) for i in range(1, name.count(".") + 2)}
    for t in targets:
        if not t.startswith("msopt"):
            continue
        parts = t.split(".")
        for i in range(2, len(parts) + 1):
            mod = ".".join(parts[:i])
            if mod in MODULES and (mod == t or mod not in own):
                out.add(mod)
        if t == "msopt" and name != "msopt":
            out.add(t)
    out.discard(name)
    return out


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _cycles(graph: dict) -> list:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_walk_sees_the_imports():
    """The walk finds known edges (so that the absence of circles means something)."""
    assert "msopt.approximation" in GRAPH["msopt.flutter"]
    assert "msopt.fit" in GRAPH["msopt.spec"]  # the package __init__ runs first
    assert "msopt.aero" in GRAPH["msopt.constraints"]
    assert "msopt.io" in GRAPH["msopt.sections"]  # a function-level import
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_no_module_imports_a_module_that_imports_it_back():
    assert not GRAPH["msopt"] & {m for m in GRAPH if "msopt" in GRAPH[m]}
    assert _cycles(GRAPH) == []


def _below(name: str) -> set:
    """Every module that ``name`` imports, directly or through others."""
    seen, todo = set(), [name]
    while todo:
        for m in GRAPH[todo.pop()] - seen:
            seen.add(m)
            todo.append(m)
    return seen


def test_the_analyses_do_not_depend_on_the_fit_engine():
    """The fitted approximation, the table interpolation, the state-space model and both
    flutter methods lie below the fit engine (which uses the interpolation for flutter
    constraints) and below the settings and problem-file layers."""
    above = {"msopt.fit", "msopt.spec", "msopt.sections", "msopt.problemfile", "msopt.build",
             "msopt.cli", "msopt.compare"}
    for name in ("msopt.approximation", "msopt.interp", "msopt.ase", "msopt.flutter"):
        assert not _below(name) & above, (name, sorted(_below(name) & above))
    assert "msopt.flutter" not in _below("msopt.fit")
    assert "msopt.interp" in _below("msopt.fit")


def _long_functions(path: pathlib.Path) -> list:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    return [(node.name, node.lineno, node.end_lineno - node.lineno + 1)
            for node in ast.walk(tree)
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            and node.end_lineno - node.lineno + 1 > LONGEST]


@pytest.mark.parametrize("name", sorted(MODULES))
def test_no_function_is_longer_than_100_lines(name):
    assert _long_functions(MODULES[name]) == []
