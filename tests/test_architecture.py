"""The package's layers: imports run one way, no two modules import each other (through any chain), the kernel
declaration needs no CasADi, loading needs no model."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "mmbc_casadi"

LAYERS = (
    ("errors", "files", "validate"),
    ("arm",),
    ("kernels",),
    ("casadi_api",),
    ("runtime",),
    ("model",),
    ("sim",),
    ("estimators",),
    ("config",),
    ("loop",),
    ("studies",),
    ("cli", "codegen", "__main__"),
)
"""Bottom to top: a module may import its own layer and the layers below it, never one above."""

RANK = {name: i for i, names in enumerate(LAYERS) for name in names}


def layer_of(module: str) -> str:
    """``mmbc_casadi.sim.plant`` -> ``sim``."""
    return module.split(".")[1]


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, imported mmbc_casadi module) of every import in ``path``, function-level ones included."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("mmbc_casadi."):
            found.append((node.lineno, node.module))
            found.extend((node.lineno, f"{node.module}.{a.name}") for a in node.names
                         if (PACKAGE / node.module.split(".", 1)[1].replace(".", "/") / f"{a.name}.py").exists())
        elif isinstance(node, ast.Import):
            found.extend((node.lineno, a.name) for a in node.names if a.name.startswith("mmbc_casadi."))
        elif isinstance(node, ast.ImportFrom) and node.level:
            pytest.fail(f"{path}:{node.lineno}: relative import; the package imports by absolute name")
    return found


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if p.name != "__init__.py" or p.parent != PACKAGE)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_run_down_the_layers(path):
    own = path.relative_to(PACKAGE).parts[0].removesuffix(".py")
    for line, module in imports(path):
        other = layer_of(module)
        assert RANK[other] <= RANK[own], f"{path.relative_to(PACKAGE)}:{line} imports {module} (a higher layer)"


def module_name(path: Path) -> str:
    """``.../mmbc_casadi/sim/plant.py`` -> ``mmbc_casadi.sim.plant``; a package's ``__init__.py`` -> the package."""
    parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _type_checking_lines(tree: ast.Module) -> set[int]:
    """The lines of every ``if TYPE_CHECKING:`` block: imports for annotations alone, never run."""
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for child in node.body:
                lines.update(range(child.lineno, (child.end_lineno or child.lineno) + 1))
    return lines


def runtime_imports(path: Path, known: set[str]) -> set[str]:
    """The package's modules ``path`` imports when run, function-level imports included.

    ``from package import name`` is an import of the module ``package.name`` when there is one, else of the
    package; imports under ``if TYPE_CHECKING:`` are left out (they run only in a type checker).
    """
    tree = ast.parse(path.read_text(), str(path))
    skip = _type_checking_lines(tree)
    found: set[str] = set()
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.ImportFrom) and node.module and node.module.split(".")[0] == "mmbc_casadi":
            subs = {f"{node.module}.{a.name}" for a in node.names} & known
            found |= subs
            if len(subs) < len(node.names):
                found.add(node.module)
        elif isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name.split(".")[0] == "mmbc_casadi"}
    return found & known


def import_graph() -> dict[str, set[str]]:
    """Every module of the package and the modules it imports when run."""
    paths = {module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {name: runtime_imports(path, set(paths)) - {name} for name, path in paths.items()}


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = [stack.pop()]
            while component[-1] != v:
                component.append(stack.pop())
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycles():
    found = cycles(import_graph())
    assert not found, "modules that import each other (through a chain): " + "; ".join(" <-> ".join(c) for c in found)


def test_the_cycle_finder_finds_a_function_level_cycle():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert cycles(graph) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_every_module_has_a_layer():
    assert {p.relative_to(PACKAGE).parts[0].removesuffix(".py") for p in MODULES} <= set(RANK)


def test_the_declaration_needs_no_casadi():
    tree = ast.parse((PACKAGE / "kernels" / "declaration.py").read_text())
    names = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    names |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not {m for m in names if m and m.split(".")[0] == "casadi"}


def test_loading_a_model_imports_neither_casadi_nor_the_symbolic_model():
    code = ("import sys, mmbc_casadi; mmbc_casadi.load_model('puma560', backend='compiled'); "
            "print(sorted(m for m in ('casadi', 'mmbc_casadi.arm.symbolic', 'mmbc_casadi.kernels.expressions') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"
