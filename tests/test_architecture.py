"""The import structure, read from the sources with ``ast`` (nothing is imported or run).

Three rules (issue 17):

* the core (body, gli, subtangles, tanglelist, descriptor, distance) is pure computation: it
  imports no I/O -- none of tangleidx's file modules (bvh_io, index, ...), no h5py, click,
  tqdm or the CLI, and none of the standard library's file, process or serialisation modules;
  within tangleidx it uses only the core itself, the error types and the thread helper;
* nothing in tangleidx imports the CLI (``tangleidx_cli``, the ``cli/`` folder): the library
  reports through return values, exceptions and callbacks, and the CLI decides what is shown;
* no module imports another module's private (underscore) name, neither by
  ``from m import _x`` nor as ``m._x`` of a module it imported: what another module needs is
  public in the right place.

Function-level imports count as much as top-level ones. The checker itself is tested on small
sources that break each rule, so that a rule cannot pass vacuously.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
# Source folder -> the package name it installs as (pyproject's package-dir).
PACKAGES = {"tangleidx": "tangleidx", "cli": "tangleidx_cli"}

CORE = ("body", "gli", "subtangles", "tanglelist", "descriptor", "distance")
# Within tangleidx the core may use itself, the error types and the thread helper; every other
# tangleidx module reads or writes files (bvh_io, skeleton, index, chunks, fsutil, verify,
# build, pairing, refs, graph, synth, render, samples) or sits on top of them (search).
CORE_MAY_USE = set(CORE) | {"errors", "parallel"}
# Outside tangleidx: the file formats, the CLI and progress libraries, and the standard
# library's modules that reach files, processes or the network, or serialise to bytes/text.
IO_MODULES = {
    "h5py", "click", "tqdm", "bvh", "matplotlib", "networkx", "tangleidx_cli", "cli",
    "os", "io", "pathlib", "shutil", "tempfile", "glob", "fnmatch", "mmap", "pickle", "shelve",
    "json", "csv", "tomllib", "sqlite3", "gzip", "bz2", "lzma", "zlib", "zipfile", "tarfile",
    "subprocess", "socket", "urllib", "http", "logging", "sys",
}
# The helpers the core may use are held to the same list, except that the thread helper asks
# ``os`` how many CPUs this process may run on (no file is touched).
HELPER_ALLOWED_IO = {"parallel": {"os"}}


def _module_name(path: Path) -> str:
    """Dotted name of a source file; a package's ``__init__`` keeps its ``.__init__``, so that
    the package its relative imports start from is always the name less its last part."""
    folder = next(f for f in PACKAGES if (REPO / f) in path.parents)
    parts = path.relative_to(REPO / folder).with_suffix("").parts
    return ".".join((PACKAGES[folder],) + parts)


def _from_target(node: ast.ImportFrom, module: str) -> str:
    """The module a ``from ... import`` statement of ``module`` reads, relative levels resolved."""
    if not node.level:
        return node.module or ""
    base = module.split(".")[:-1]
    base = base[:len(base) - (node.level - 1)]
    return ".".join(base + ([node.module] if node.module else []))


def imports_of(source: str, module: str) -> list[tuple[str, str | None, int]]:
    """Every import of ``source`` (the module named ``module``) as (imported module, name or
    None, line); ``from p import m`` of a submodule m is given as (p, m)."""
    out = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            out.extend((alias.name, None, node.lineno) for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            target = _from_target(node, module)
            out.extend((target, alias.name, node.lineno) for alias in node.names)
    return out


FOLDERS = {package: folder for folder, package in PACKAGES.items()}


def _is_submodule(package: str, name: str | None) -> bool:
    """Whether ``from package import name`` imports a module (a file or a subpackage)."""
    if not name:
        return False
    top, *rest = package.split(".")
    folder = REPO.joinpath(FOLDERS[top], *rest)
    return (folder / f"{name}.py").exists() or (folder / name / "__init__.py").exists()


def _project_submodule(target: str, name: str | None) -> tuple[str, str] | None:
    """(package, submodule) when the import reaches a project module, else None
    (``__init__`` for a name taken from the package itself)."""
    parts = target.split(".")
    if parts[0] not in PACKAGES.values():
        return None
    if len(parts) > 1:
        return parts[0], parts[1]
    return parts[0], name if _is_submodule(parts[0], name) else "__init__"


def core_violations(source: str, module: str) -> list[str]:
    """Imports of I/O by a core module (or by a helper the core uses)."""
    allowed_io = HELPER_ALLOWED_IO.get(module.split(".", 1)[-1], set())
    found = []
    for target, name, line in imports_of(source, module):
        sub = _project_submodule(target, name)
        if sub is not None:
            package, mod = sub
            if package != "tangleidx" or mod not in CORE_MAY_USE:
                found.append(f"{module}:{line} imports {package}.{mod}")
            continue
        top = target.split(".")[0]
        if top in IO_MODULES and top not in allowed_io:
            found.append(f"{module}:{line} imports {target}")
    return found


def cli_violations(source: str, module: str) -> list[str]:
    """Imports of the CLI by a library module."""
    return [f"{module}:{line} imports {target}" + (f".{name}" if name else "")
            for target, name, line in imports_of(source, module)
            if target.split(".")[0] in ("tangleidx_cli", "cli")]


def _private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def private_violations(source: str, module: str) -> list[str]:
    """Private names of other project modules taken by ``from m import _x`` or as ``m._x``
    of a project module ``m`` bound by an import (``import p.m as m``, ``from p import m``)."""
    tree = ast.parse(source)
    found = []
    bound: dict[str, str] = {}          # local name -> the project module bound to it
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.split(".")[0] in PACKAGES.values() and alias.asname:
                    bound[alias.asname] = alias.name
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            target = _from_target(node, module)
            if target.split(".")[0] not in PACKAGES.values():
                continue
            for alias in node.names:
                if _private(alias.name):
                    found.append(f"{module}:{node.lineno} imports {target}.{alias.name}")
                elif _is_submodule(target, alias.name):
                    bound[alias.asname or alias.name] = f"{target}.{alias.name}"
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in bound
                and _private(node.attr)):
            found.append(f"{module}:{node.lineno} uses {bound[node.value.id]}.{node.attr}")
    return found


def _sources(folder: str) -> list[Path]:
    return sorted(p for p in (REPO / folder).rglob("*.py") if "__pycache__" not in p.parts)


def _ids(paths: list[Path]) -> list[str]:
    return [p.relative_to(REPO).as_posix() for p in paths]


CORE_FILES = [REPO / "tangleidx" / f"{m}.py" for m in sorted(CORE_MAY_USE)]
LIBRARY_FILES = _sources("tangleidx")
ALL_FILES = _sources("tangleidx") + _sources("cli")


def test_the_sources_are_found():
    """The globs see the package (a moved folder must not make every rule pass on nothing)."""
    assert {p.stem for p in LIBRARY_FILES} >= set(CORE) | {"index", "build", "search", "errors", "__main__"}
    assert {p.stem for p in _sources("cli")} >= {"main", "commands"}
    assert all(p.exists() for p in CORE_FILES)


@pytest.mark.parametrize("path", CORE_FILES, ids=_ids(CORE_FILES))
def test_core_imports_no_io(path):
    assert core_violations(path.read_text(), _module_name(path)) == []


@pytest.mark.parametrize("path", LIBRARY_FILES, ids=_ids(LIBRARY_FILES))
def test_library_does_not_import_the_cli(path):
    assert cli_violations(path.read_text(), _module_name(path)) == []


@pytest.mark.parametrize("path", ALL_FILES, ids=_ids(ALL_FILES))
def test_no_module_imports_another_modules_private_names(path):
    assert private_violations(path.read_text(), _module_name(path)) == []


# ---------------------------------------------------------------------------------------
# The checker on sources that break each rule (and on ones that keep it).
# ---------------------------------------------------------------------------------------

@pytest.mark.parametrize("source, expect", [
    ("from .index import open_index\n", "imports tangleidx.index"),
    ("from . import bvh_io\n", "imports tangleidx.bvh_io"),
    ("import tangleidx.build\n", "imports tangleidx.build"),
    ("import h5py\n", "imports h5py"),
    ("def f():\n    from tqdm import tqdm\n", "imports tqdm"),
    ("import os.path\n", "imports os.path"),
    ("from pathlib import Path\n", "imports pathlib"),
    ("from tangleidx_cli.main import main\n", "imports tangleidx_cli.main"),
])
def test_core_rule_catches_io(source, expect):
    found = core_violations(source, "tangleidx.distance")
    assert len(found) == 1 and expect in found[0]


def test_core_rule_allows_the_core_and_its_helpers():
    source = ("import numpy as np\nfrom numba import njit\nfrom . import body\nfrom .errors import InputError\n"
              "from .parallel import over_ranges\nfrom .tanglelist import TangleTable\nimport math, time\n")
    assert core_violations(source, "tangleidx.descriptor") == []
    assert core_violations("import os\n", "tangleidx.parallel") == []      # CPU affinity only
    assert core_violations("import os\n", "tangleidx.errors") != []


def test_cli_rule_catches_an_import_of_the_cli():
    assert cli_violations("def f():\n    from tangleidx_cli import output\n", "tangleidx.build") != []
    assert cli_violations("import tangleidx_cli.main\n", "tangleidx.search") != []
    assert cli_violations("from .index import open_index\n", "tangleidx.search") == []


@pytest.mark.parametrize("source", [
    "from .index import _read\n",
    "from tangleidx.index import _read\n",
    "from .commands import _open\n",
    "from . import index\nindex._read(1)\n",
    "from . import index as ix\nix._read(1)\n",
    "import tangleidx.index as ix\nix._read(1)\n",
    "from tangleidx import index\nx = index._HDF5_SIGNATURE\n",
])
def test_private_rule_catches_private_names(source):
    assert private_violations(source, "tangleidx.search") != [], source


def test_private_rule_allows_public_names_and_own_privates():
    source = ("from .index import Index, open_index\nfrom . import body\nimport numpy as np\n"
              "def _helper():\n    return body.N_PATHS + np._NoValue.__class__.__name__.__len__()\n"
              "x = Index.__name__\n")
    assert private_violations(source, "tangleidx.search") == []


def test_relative_imports_resolve_from_packages_and_their_modules():
    """``from .. import x`` in a subpackage's __init__ and ``from . import x`` in its __main__
    both reach the right modules (the samples package has both)."""
    assert imports_of("from .. import body\n", "tangleidx.samples.__init__") == [("tangleidx", "body", 1)]
    assert imports_of("from . import make_scene\n", "tangleidx.samples.__main__") == [
        ("tangleidx.samples", "make_scene", 1)]
    assert imports_of("from .index import Index\n", "tangleidx.search") == [("tangleidx.index", "Index", 1)]
    assert private_violations("from .. import index as ix\nix._read(1)\n", "tangleidx.samples.__init__") != []
