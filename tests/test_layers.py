"""The package's import layers (README "Layout"): every import of ``pipeline/``, at module and
function level (``TYPE_CHECKING`` ones included), goes to the importing module's own layer or
below, and the import graph has no cycle."""

from __future__ import annotations

import ast
import re
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def readme_layers() -> list[list[str]]:
    """The README's layers, lowest first, each a list of top-level names of ``pipeline``."""
    text = (ROOT / "README.md").read_text()
    block = re.search(r"<!-- layers -->\n```\n(.*?)```", text, re.S)
    assert block, "README.md has no <!-- layers --> block"
    return [line.split() for line in block.group(1).splitlines() if line.strip()]


def module_name(package: Path, path: Path) -> str:
    parts = list(path.relative_to(package.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(package: Path) -> dict[str, set[str]]:
    """``{module: modules of the package it imports}`` over every ``.py`` file below ``package``
    (an imported name that is itself a module counts as that module)."""
    files = {module_name(package, p): p for p in package.rglob("*.py")}
    top = package.name
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        here = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        found = set()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names if a.name.split(".")[0] == top}
            elif isinstance(node, ast.ImportFrom):
                base = (here[:len(here) - node.level + 1] if node.level else [])
                target = ".".join(base + ([node.module] if node.module else []))
                if target.split(".")[0] != top:
                    continue
                for a in node.names:
                    found.add(f"{target}.{a.name}" if f"{target}.{a.name}" in files else target)
            elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                  and node.func.attr == "import_module" and node.args
                  and isinstance(node.args[0], ast.Constant) and str(node.args[0].value).startswith(top)):
                found.add(node.args[0].value)  # importlib.import_module("pipeline.x"): an import all the same
        graph[name] = {m for m in found if m != name}
    return graph


def layer_of(module: str, layers: list[list[str]]) -> int:
    """The layer of ``pipeline.x.y`` is that of ``x`` (``__init__`` for the package itself)."""
    parts = module.split(".")
    head = parts[1] if len(parts) > 1 else "__init__"
    for i, names in enumerate(layers):
        if head in names:
            return i
    raise AssertionError(f"{module}: {head!r} is in no layer of README.md's Layout")


def violations(package: Path, layers: list[list[str]]) -> list[str]:
    """Every import that goes to a higher layer, and every cycle, in words."""
    graph = imports(package)
    out = [f"{a} imports {b} (layer {layer_of(b, layers) + 1} above its {layer_of(a, layers) + 1})"
           for a in sorted(graph) for b in sorted(graph[a]) if layer_of(b, layers) > layer_of(a, layers)]
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                out.append("cycle: " + " -> ".join(stack[stack.index(n):] + [n]))
            elif n in graph and n not in state:
                visit(n)
        stack.pop()
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m)
    return out


def planted(tmp_path: Path, module: str, code: str) -> Path:
    """A copy of the package with ``code`` appended to ``module`` (a path below ``pipeline/``)."""
    copy = tmp_path / "pipeline"
    shutil.copytree(ROOT / "pipeline", copy, ignore=shutil.ignore_patterns("__pycache__", "*.nbi", "*.nbc"))
    (copy / module).write_text((copy / module).read_text() + code)
    return copy


def test_every_import_goes_down_the_layers_and_none_is_in_a_cycle():
    layers = readme_layers()
    assert violations(ROOT / "pipeline", layers) == []
    # every top-level module and subpackage is in exactly one layer
    names = [n for layer in layers for n in layer]
    assert len(names) == len(set(names))
    tree = {p.stem for p in (ROOT / "pipeline").glob("*.py")} | {
        p.name for p in (ROOT / "pipeline").iterdir() if (p / "__init__.py").exists()}
    assert tree == set(names), (sorted(tree - set(names)), sorted(set(names) - tree))


def test_the_model_imports_nothing_of_the_package_outside_it():
    graph = imports(ROOT / "pipeline")
    outside = {(a, b) for a, bs in graph.items() if a.startswith("pipeline.model")
               for b in bs if not b.startswith("pipeline.model")}
    assert outside == set()


@pytest.mark.parametrize("module,line,expect", [
    ("model/lattice.py", "from ..api import run_sweep", "pipeline.model.lattice imports pipeline.api"),
    ("plan.py", "from .dataset import build_dataset", "pipeline.plan imports pipeline.dataset"),
    ("store.py", "from .store import write_netcdf", None),  # its own module: not an import of another
    ("dataset.py", "from .run import run_plan", "pipeline.dataset imports pipeline.run"),
])
def test_a_planted_upward_import_is_found(tmp_path, module, line, expect):
    """The check itself: an upward import planted in a copy of the package is reported, with the
    cycle it closes where it closes one."""
    copy = planted(tmp_path, module, f"\n\ndef _planted():\n    {line}\n")
    found = violations(copy, readme_layers())
    if expect is None:
        assert found == []
    else:
        assert any(v.startswith(expect) for v in found), found
        if module == "dataset.py":  # run imports dataset: the planted import closes a cycle too
            assert any(v.startswith("cycle:") and "pipeline.run" in v for v in found), found


def private_imports(package: Path) -> list[str]:
    """Every ``from ... import _name`` of one module of the package from another: a name used
    across modules is public (a private module of a package, ``_x.py``, would be one too)."""
    out = []
    for path in sorted(package.rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").split(".")[0] == package.name):
                out += [f"{path.relative_to(package.parent)}: {node.module or '.'}.{a.name}"
                        for a in node.names if a.name.startswith("_") and not a.name.startswith("__")]
    return out


def test_no_module_imports_a_private_name_of_another():
    assert private_imports(ROOT / "pipeline") == []


def test_a_planted_private_import_is_found(tmp_path):
    copy = planted(tmp_path, "run.py", "\n\ndef _planted():\n    from .store import _encoding\n")
    assert private_imports(copy) == ["pipeline/run.py: store._encoding"]


FILE_IO = re.compile(r"\bnetCDF4\b|open_dataset|open_mfdataset|to_netcdf|open_dataarray")


def netcdf_outside_storage(package: Path) -> list[str]:
    """Lines outside ``store.py`` that open or write a netCDF file themselves (docstrings and
    comments aside): every task file, exact file and dataset is read and written by the storage
    layer."""
    out = []
    for path in sorted(package.rglob("*.py")):
        if path.relative_to(package) == Path("store.py"):
            continue
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] + [getattr(node, "module", None) or ""]
                if any(n.split(".")[0] == "netCDF4" for n in names):
                    out.append(f"{path.relative_to(package.parent)}:{node.lineno}: imports netCDF4")
            elif isinstance(node, ast.Attribute) and FILE_IO.fullmatch(node.attr):
                out.append(f"{path.relative_to(package.parent)}:{node.lineno}: .{node.attr}")
    return out


def test_only_the_storage_layer_reads_or_writes_netcdf():
    assert netcdf_outside_storage(ROOT / "pipeline") == []


def test_a_planted_netcdf_read_outside_storage_is_found(tmp_path):
    copy = planted(tmp_path, "api.py", "\n\ndef _planted(p):\n    import xarray as xr\n    return xr.open_dataset(p)\n")
    assert [v.split(": ")[1] for v in netcdf_outside_storage(copy)] == [".open_dataset"]


POSITIONAL_SUBJECTS = {("pipeline.api", "exact"): 2, ("pipeline.api", "simulate"): 2}
"""Public functions whose first defaulted parameters are their subject, not options: the README's
``pipeline.exact("chain", 64)`` (lattice and L)."""


def positional_options(package: Path) -> list[str]:
    """Public functions of the package (Numba kernels aside) that take more than one option
    (defaulted parameter) positionally: ``f(x, a=1, b=2)`` can be called ``f(x, 2, 1)``."""
    out = []
    for path in sorted(package.rglob("*.py")):
        mod = module_name(package, path)
        for node in ast.parse(path.read_text(), str(path)).body:
            if not isinstance(node, ast.FunctionDef) or node.name.startswith("_"):
                continue
            if any(k in ast.unparse(d) for d in node.decorator_list for k in ("njit", "overload", "intrinsic")):
                continue
            positional = len(node.args.defaults) - POSITIONAL_SUBJECTS.get((mod, node.name), 0)
            if positional > 1:
                out.append(f"{mod}.{node.name}: {positional} options positional")
    return out


def test_options_are_keyword_only():
    assert positional_options(ROOT / "pipeline") == []


def test_a_planted_positional_option_is_found(tmp_path):
    copy = planted(tmp_path, "plan.py", "\n\ndef planted(x, a=1, b=2):\n    return x\n")
    assert positional_options(copy) == ["pipeline.plan.planted: 2 options positional"]


def test_the_readme_stages_name_the_tree():
    """README's "Layout" names every top-level module and subpackage of ``pipeline/`` and every file of
    ``model/``, and every path it names exists."""
    text = (ROOT / "README.md").read_text()
    block = re.search(r"The stages:\n\n```\n(.*?)```", text, re.S).group(1)
    named = set(re.findall(r"pipeline/[\w/]+(?:\.py)?/?", block))
    for path in named:
        assert (ROOT / path.rstrip("/")).exists() or (ROOT / path).exists(), path
    words = set(re.findall(r"[\w]+\.py", block))
    top = {p.name for p in (ROOT / "pipeline").glob("*.py")} - {"__init__.py", "__main__.py"}
    model = {p.name for p in (ROOT / "pipeline" / "model").glob("*.py")} - {"__init__.py"}
    subpackages = {p.name for p in (ROOT / "pipeline").iterdir() if (p / "__init__.py").exists()}
    assert top - words == set() and model - words == set(), (sorted(top - words), sorted(model - words))
    assert {s for s in subpackages if f"pipeline/{s}/" not in block} == set()


LONGEST = 80
"""Lines (docstring included) a plain-Python function of the package may take."""


def long_functions(package: Path) -> list[str]:
    """Functions over :data:`LONGEST` lines; a Numba kernel may be longer where a comment above it
    says why (its body is what the compiler specialises as a whole)."""
    out = []
    for path in sorted(package.rglob("*.py")):
        lines = path.read_text().splitlines()
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if not isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                continue
            size = node.end_lineno - node.lineno + 1
            if size <= LONGEST:
                continue
            compiled = any("njit" in ast.unparse(d) for d in node.decorator_list)
            first = min([d.lineno for d in node.decorator_list] + [node.lineno])
            explained = first >= 2 and lines[first - 2].lstrip().startswith("#")
            if not (compiled and explained):
                out.append(f"{path.relative_to(package.parent)}:{node.lineno} {node.name}: {size} lines")
    return out


def test_no_function_is_longer_than_a_screen():
    assert long_functions(ROOT / "pipeline") == []


def test_a_planted_long_function_is_found(tmp_path):
    body = "".join(f"    x{i} = {i}\n" for i in range(LONGEST))
    copy = planted(tmp_path, "plan.py", f"\n\ndef planted():\n{body}")
    assert long_functions(copy) == [f"pipeline/plan.py:{len((ROOT / 'pipeline/plan.py').read_text().splitlines()) + 3} "
                                    f"planted: {LONGEST + 1} lines"]
