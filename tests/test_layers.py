"""Imports go one way: every import of every module of sdm_core (top-level and inside functions) names a
package below its own in the layer order the package docstring declares (issue: "One direction of
imports"). Read from the source with ast, so an import that only runs on some path is checked too."""

import ast
import sys
from pathlib import Path

import pytest

import sdm_core

ROOT = Path(sdm_core.__file__).parent


def declared_layers() -> list[str]:
    line = next(line for line in sdm_core.__doc__.splitlines() if " < " in line)
    return [name.strip() for name in line.split("<")]


def package_edges():
    """(importing package, imported package, file, line) for every cross-package import inside sdm_core."""
    packages = {p.name for p in ROOT.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT)
        if len(rel.parts) == 1:
            continue  # the root modules: below every layer (checked separately) or, __init__, above them
        own = rel.parts[0]
        module = ["sdm_core", *rel.with_suffix("").parts]
        if module[-1] == "__init__":
            module = module[:-1]
            package_of = module
        else:
            package_of = module[:-1]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package_of[: len(package_of) - node.level + 1]
                    names = [base + node.module.split(".")] if node.module else [base + [a.name] for a in node.names]
                else:
                    names = [node.module.split(".")] if node.module else []
            elif isinstance(node, ast.Import):
                names = [a.name.split(".") for a in node.names]
            else:
                continue
            for name in names:
                if name[0] == "sdm_core" and len(name) > 1 and name[1] in packages and name[1] != own:
                    yield own, name[1], rel, node.lineno


def test_the_layer_order_names_every_package_once():
    layers = declared_layers()
    packages = sorted(p.name for p in ROOT.iterdir() if p.is_dir() and (p / "__init__.py").exists())
    assert sorted(layers) == packages and len(set(layers)) == len(layers)


def test_no_import_goes_up_or_sideways_in_a_cycle():
    rank = {name: k for k, name in enumerate(declared_layers())}
    upward = [f"{own} -> {other} ({path}:{line})" for own, other, path, line in package_edges()
              if rank[other] >= rank[own]]
    assert not upward, "imports against the layer order:\n" + "\n".join(upward)


def test_the_root_modules_import_no_layer():
    packages = set(declared_layers())
    for path in ROOT.glob("*.py"):
        if path.name == "__init__.py":
            continue
        found = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                name = (node.module or "").split(".")
                found.add(name[0] if node.level else (name[1] if name[0] == "sdm_core" and len(name) > 1 else ""))
                if node.level and not node.module:
                    found.update(a.name for a in node.names)
            elif isinstance(node, ast.Import):
                found.update(a.name.split(".")[1] for a in node.names if a.name.startswith("sdm_core."))
        assert not found & packages, f"{path.name} imports {sorted(found & packages)}"


@pytest.mark.parametrize("source, upward", [("geometry", "io"), ("refine", "datasets")])
def test_the_checker_sees_an_upward_import(source, upward, tmp_path, monkeypatch):
    """The check itself: a module that imports a higher layer (inside a function) is reported."""
    fake = tmp_path / "sdm_core"
    for name in declared_layers():
        (fake / name).mkdir(parents=True)
        (fake / name / "__init__.py").write_text("")
    (fake / source / "bad.py").write_text(f"def f():\n    from ..{upward} import thing\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", fake)
    edges = list(package_edges())
    assert (source, upward, Path(source) / "bad.py", 2) in edges


def private_uses():
    """(file, line, what) for every use of a private name of another module inside sdm_core: an import of
    ``_name`` (a function, class or constant; private modules of a package may be imported by it), and an
    attribute ``x._name`` that the using module does not define itself but another module does."""
    trees = {path: ast.parse(path.read_text(), str(path)) for path in sorted(ROOT.rglob("*.py"))}
    defined = {}
    for path, tree in trees.items():
        names = set()
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                names.add(node.name)
            elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
                names.add(node.attr)
            elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                names.add(node.id)
            elif isinstance(node, ast.Call) and getattr(node.func, "id", getattr(node.func, "attr", "")) in (
                    "setattr", "__setattr__", "put") and len(node.args) >= 2 and isinstance(node.args[1], ast.Constant):
                names.add(node.args[1].value)  # object.__setattr__(self, "_x", ...)
        defined[path] = {n for n in names if isinstance(n, str) and n.startswith("_") and not n.startswith("__")}
    anywhere = set().union(*defined.values())
    for path, tree in trees.items():
        rel = path.relative_to(ROOT)
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("sdm_core")):
                for alias in node.names:
                    name = alias.name
                    if not name.startswith("_") or name.startswith("__"):
                        continue
                    base = path.parent
                    for _ in range(max(node.level - 1, 0)):
                        base = base.parent
                    target = base.joinpath(*(node.module or "").split(".")) if node.level else None
                    is_module = target is not None and ((target / f"{name}.py").exists() or (target / name).is_dir())
                    if not is_module:
                        yield rel, node.lineno, f"imports {name} from {'.' * node.level}{node.module or ''}"
            elif (isinstance(node, ast.Attribute) and node.attr.startswith("_") and not node.attr.startswith("__")
                  and isinstance(node.value, ast.Name) and node.value.id not in ("self", "cls")
                  and node.attr in anywhere and node.attr not in defined[path]):
                yield rel, node.lineno, f"uses {node.value.id}.{node.attr}"


def test_no_module_uses_another_modules_private_names():
    found = [f"{path}:{line}: {what}" for path, line, what in private_uses()]
    assert not found, "private names used outside their module (make them public and documented):\n" + "\n".join(found)


def test_the_private_name_checker_sees_both_kinds(tmp_path, monkeypatch):
    fake = tmp_path / "sdm_core"
    (fake / "a").mkdir(parents=True)
    (fake / "a" / "__init__.py").write_text("")
    (fake / "a" / "_helpers.py").write_text("def _secret():\n    pass\n")
    (fake / "a" / "one.py").write_text("class Thing:\n    def __init__(self):\n        self._cache = {}\n")
    (fake / "a" / "two.py").write_text("from . import _helpers\nfrom ._helpers import _secret\n\n\n"
                                        "def f(thing):\n    return thing._cache\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", fake)
    found = {(str(path), what) for path, _, what in private_uses()}
    assert found == {("a/two.py", "imports _secret from ._helpers"), ("a/two.py", "uses thing._cache")}
