"""The install the tests run on is the lock's, and a missing optional package names its extra."""

from __future__ import annotations

import importlib.metadata
import re
import subprocess
import sys
from pathlib import Path

import pytest

from sdm_core._extras import EXTRA_OF, require
from sdm_core.exceptions import BackendUnavailableError, MissingDependencyError, SdmError
from tests.deps import require_all

ROOT = Path(__file__).parents[1]


def _locked(path: Path) -> dict[str, str]:
    pins = {}
    for line in path.read_text().splitlines():
        match = re.match(r"^([A-Za-z0-9_.\-\[\]]+)==([^\s\\;]+)", line)
        if match:
            pins[re.sub(r"\[.*\]", "", match.group(1)).lower().replace("_", "-")] = match.group(2)
    return pins


def test_the_lock_pins_every_package_with_hashes_and_torch_at_the_cpu_build():
    text = (ROOT / "requirements" / "lock.txt").read_text()
    pins = _locked(ROOT / "requirements" / "lock.txt")
    for name in ("numpy", "scipy", "networkx", "quadprog", "highspy", "pyscipopt", "casadi", "trimesh",
                 "manifold3d", "libigl", "rtree", "torch", "pytest", "hypothesis", "dask", "distributed"):
        assert name in pins, name
    assert pins["torch"] == "2.13.0+cpu"
    blocks = re.split(r"\n(?=[A-Za-z0-9])", text.split("\n", 2)[2].strip())
    assert len(blocks) == len(pins) and all("--hash=sha256:" in block for block in blocks)
    base = _locked(ROOT / "requirements" / "base.txt")
    assert set(base) == {"numpy", "scipy", "networkx", "quadprog", "daqp", "piqp", "highspy", "threadpoolctl"}
    assert all(pins[name] == version for name, version in base.items())  # the same versions as the full lock


@pytest.mark.skipif(not require_all(), reason="only the lock's environment (make test, CI) must match it")
def test_the_test_environment_is_the_lock():
    wrong = {}
    for name, version in _locked(ROOT / "requirements" / "lock.txt").items():
        try:
            got = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            got = None
        if got != version:
            wrong[name] = (version, got)
    assert not wrong, f"installed versions differ from requirements/lock.txt (locked, installed): {wrong}"


def test_require_names_the_extra_of_a_missing_package(monkeypatch):
    monkeypatch.setitem(sys.modules, "trimesh", None)  # import of trimesh now raises ModuleNotFoundError
    with pytest.raises(MissingDependencyError, match=r"^the optional package 'trimesh' is not installed; "
                       r"install it with: pip install 'sdm_core\[geometry\]'$"):
        require("trimesh")
    monkeypatch.setitem(sys.modules, "notapackage", None)
    with pytest.raises(MissingDependencyError, match=r"install it with: pip install notapackage$"):
        require("notapackage")
    assert issubclass(MissingDependencyError, SdmError) and issubclass(MissingDependencyError, ImportError)
    assert issubclass(BackendUnavailableError, MissingDependencyError)
    assert {EXTRA_OF[m] for m in ("torch", "pyscipopt", "casadi", "manifold3d", "distributed")} == {
        "nets", "scip", "bonmin", "geometry", "dask"}


def test_an_import_error_inside_an_installed_package_is_not_called_missing(monkeypatch, tmp_path):
    (tmp_path / "brokenpkg").mkdir()
    (tmp_path / "brokenpkg" / "__init__.py").write_text("import a_module_that_does_not_exist\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(ModuleNotFoundError, match="a_module_that_does_not_exist") as caught:
        require("brokenpkg")
    assert not isinstance(caught.value, MissingDependencyError)


_WITHOUT = ("import sys\nfor m in {mods!r}: sys.modules[m] = None\n"
            "from sdm_core.cli.main import main\nsys.exit(main(sys.argv[1:]))\n")


@pytest.mark.parametrize(("blocked", "args", "extra"), [
    (("torch",), ["train", "{tmp}", "-o", "{tmp}/model"], "nets"),
    (("trimesh",), ["analyze", "{tmp}/parts", "-o", "{tmp}/a.json"], "geometry"),
    (("matplotlib",), ["demo", "--layouts-only", "-o", "{tmp}/demo"], "geometry"),
])
def test_the_cli_names_the_missing_extra(tmp_path, blocked, args, extra):
    (tmp_path / "parts").mkdir()
    (tmp_path / "parts" / "seat.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n")
    run = subprocess.run([sys.executable, "-c", _WITHOUT.format(mods=blocked),
                          *[a.format(tmp=tmp_path) for a in args]], capture_output=True, text=True)
    assert run.returncode == 1, run.stderr
    assert f"is not installed; install it with: pip install 'sdm_core[{extra}]'" in run.stderr
    assert "Traceback" not in run.stderr


def test_importing_the_networks_without_torch_names_the_extra():
    code = ("import sys; sys.modules['torch'] = None\n"
            "try:\n    import sdm_core.nets\nexcept Exception as err:\n    print(type(err).__name__, err)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == ("MissingDependencyError the optional package 'torch' is not installed; install it "
                           "with: pip install 'sdm_core[nets]'")
