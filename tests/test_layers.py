"""The import direction of fegran's layers (docs/DEVELOPING.md, "Layers").

Every module under fegran/ is parsed (ast: module-level and function-level imports, relative ones
resolved); an import from a higher layer, an import between the two packages of one layer, a cycle
between subpackages, a cycle between the modules of one subpackage, or an import of a module that does
not exist fails.  No module is imported, so the test needs no dolfinx.
"""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "fegran"

#: the layers, bottom to top; a package may import its own modules and those of lower layers only
LAYERS = [
    ["base"],                      # leaves: dolfinx_compat, errors, atomic, jsonutil, petsc_options, mesh, clusters, io
    ["constitutive"],              # constitutive relations
    ["strip"],                     # 1D strip state and its stability
    ["steady"],                    # 2D forms, bordered solver, linear stability
    ["continuation", "wnl"],       # continuation in Delta; weakly nonlinear analysis
    ["evolve"],                    # time stepping
    ["figures"],                   # pictures of the results
    ["reproduce"],                 # the reproduction report
    ["api"],                       # the study in the paper's units (import fegran)
    ["cli"],                       # the fegran command
    ["__main__"],                  # python -m fegran
]
LAYER = {pkg: i for i, layer in enumerate(LAYERS) for pkg in layer}


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules():
    return {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def imports_of(path: Path):
    """``(line, imported module)`` for every fegran import in ``path``, including those inside functions."""
    name = module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    known = modules()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names if a.name.split(".")[0] == "fegran"]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            if mod.split(".")[0] != "fegran":
                continue
            for a in node.names:         # "from fegran.x import y": y may be a module
                sub = f"{mod}.{a.name}"
                out.append((node.lineno, sub if sub in known else mod))
    return out


def package_of(mod: str) -> str:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else ""      # "" is fegran itself (``__version__``)


def test_every_package_has_a_layer():
    pkgs = {package_of(m) for m in modules()} - {""}
    assert pkgs <= set(LAYER), f"assign these to a layer in tests/test_layers.py and docs/DEVELOPING.md: {pkgs - set(LAYER)}"
    for pkg in pkgs - {"__main__"}:
        assert (ROOT / pkg / "__init__.py").is_file(), pkg


def test_every_subpackage_declares_its_api():
    for pkg in sorted(LAYER):
        init = ROOT / pkg / "__init__.py"
        if not init.exists():
            continue
        tree = ast.parse(init.read_text())
        names = [t.id for n in tree.body if isinstance(n, ast.Assign) for t in n.targets if isinstance(t, ast.Name)]
        assert "__all__" in names, f"fegran/{pkg}/__init__.py has no __all__"


def test_the_imported_modules_exist():
    known = modules()
    bad = [f"{p.relative_to(ROOT.parent)}:{line}: {mod}" for m, p in known.items() for line, mod in imports_of(p)
           if mod != "fegran" and mod not in known]
    assert not bad, "imports of modules that do not exist:\n" + "\n".join(bad)


def test_imports_go_down_the_layers():
    bad = []
    for m, p in modules().items():
        me = package_of(m)
        if me == "":
            continue
        for line, mod in imports_of(p):
            other = package_of(mod)
            if other in ("", me):
                continue
            if LAYER[other] >= LAYER[me]:
                bad.append(f"{p.relative_to(ROOT.parent)}:{line}: {m} (layer {LAYER[me]}) imports {mod} "
                           f"(layer {LAYER[other]})")
    assert not bad, "imports from the same or a higher layer:\n" + "\n".join(bad)


def test_no_cycle_between_subpackages():
    graph = {}
    for m, p in modules().items():
        me = package_of(m)
        for _, mod in imports_of(p):
            other = package_of(mod)
            if other not in ("", me):
                graph.setdefault(me, set()).add(other)
    state = {}

    def visit(n, path):
        if state.get(n) == 1:
            pytest.fail("import cycle between subpackages: " + " -> ".join(path[path.index(n):] + [n]))
        if state.get(n) == 2:
            return
        state[n] = 1
        for k in sorted(graph.get(n, ())):
            visit(k, path + [n])
        state[n] = 2

    for n in sorted(graph):
        visit(n, [])


def _find_cycle(graph):
    """One cycle of the directed ``graph`` (``{node: set of nodes}``) as a list of nodes, or None."""
    state, stack = {}, []

    def visit(n):
        state[n] = 1
        stack.append(n)
        for k in sorted(graph.get(n, ())):
            if state.get(k) == 1:
                return stack[stack.index(k):] + [k]
            if state.get(k) is None:
                found = visit(k)
                if found:
                    return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(graph):
        if state.get(n) is None:
            found = visit(n)
            if found:
                return found
    return None


def test_no_cycle_inside_a_subpackage():
    """The modules of one subpackage import each other without a cycle (a package's ``__init__`` counts as
    a module: a submodule that imports from its own package's ``__init__`` closes a cycle)."""
    graph = {}
    for m, p in modules().items():
        me = package_of(m)
        if me == "":
            continue
        for _, mod in imports_of(p):
            if mod != m and package_of(mod) == me and mod in modules():
                graph.setdefault(m, set()).add(mod)
    cycle = _find_cycle(graph)
    assert cycle is None, "import cycle inside a subpackage: " + " -> ".join(cycle)


def _fake_package(root, files):
    """A fegran tree under ``root`` with ``files`` (path -> text); every folder gets an ``__init__.py``."""
    pkg = root / "fegran"
    for name, text in {"__init__.py": "", **files}.items():
        f = pkg / name
        f.parent.mkdir(parents=True, exist_ok=True)
        if not (f.parent / "__init__.py").exists():
            (f.parent / "__init__.py").write_text("__all__ = []\n")
        f.write_text(text)
    return pkg


def test_the_checker_sees_a_violation(tmp_path, monkeypatch):
    """The checks above would fail on an upward import (in a function) and on a relative one."""
    pkg = _fake_package(tmp_path, {"strip/shooting.py": "",
                                   "base/io.py": "def f():\n    from fegran.strip import shooting\n",
                                   "base/mesh.py": "from ..strip.shooting import x\n"})
    monkeypatch.setitem(globals(), "ROOT", pkg)
    with pytest.raises(AssertionError, match=r"(?s)base/io.py:2.*base/mesh.py:1"):
        test_imports_go_down_the_layers()


def test_the_checker_sees_a_cycle_inside_a_subpackage(tmp_path, monkeypatch):
    """A module-level import one way and a function-level import back is a cycle."""
    pkg = _fake_package(tmp_path, {"base/a.py": "from fegran.base.b import g\n",
                                   "base/b.py": "def g():\n    from fegran.base import a\n",
                                   "base/c.py": "from fegran.base.a import x\n"})
    monkeypatch.setitem(globals(), "ROOT", pkg)
    with pytest.raises(AssertionError, match=r"fegran\.base\.a -> fegran\.base\.b -> fegran\.base\.a"):
        test_no_cycle_inside_a_subpackage()


def test_no_flat_modules():
    """Every module lives in its layer's package: fegran/ itself holds only __init__.py and __main__.py."""
    assert sorted(p.name for p in ROOT.glob("*.py")) == ["__init__.py", "__main__.py"]
