"""The layering: fmus <- orchestrator <- agents <- reports <- seaair (the application). A library never
imports a layer above it, and there are no import cycles. Read from the source (every import statement,
those inside functions included), so a lazy import cannot hide a violation."""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT

# folder in the checkout -> its package once installed
PACKAGES = {"orchestrator": "seaair.orchestrator", "agents": "seaair.agents", "reports": "seaair.reports",
            "seaair": "seaair"}
LAYER = {"seaair.orchestrator": 0, "seaair.agents": 1, "seaair.reports": 2, "seaair": 3}


def module_name(path: Path) -> str:
    rel = path.relative_to(ROOT)
    parts = [PACKAGES[rel.parts[0]], *rel.parts[1:]]
    parts[-1] = parts[-1].removesuffix(".py")
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def sources() -> dict[str, Path]:
    return {module_name(p): p for folder in PACKAGES for p in sorted((ROOT / folder).rglob("*.py"))}


def imports_of(module: str, path: Path) -> set[str]:
    """The seaair modules a file imports (relative imports resolved)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    found = set()
    for node in _runtime_nodes(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*anchor, base] if base else anchor)
            found.add(base)
            found |= {f"{base}.{a.name}" for a in node.names}  # `from pkg import module`
    known = sources()
    return {m for m in found if m in known}


def _runtime_nodes(tree: ast.AST) -> list[ast.AST]:
    """Every node but those under `if TYPE_CHECKING:` (imports for type hints only never run)."""
    out: list[ast.AST] = []
    stack = [tree]
    while stack:
        node = stack.pop()
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            stack.extend(node.orelse)
            continue
        out.append(node)
        stack.extend(ast.iter_child_nodes(node))
    return out


def layer(module: str) -> int:
    for prefix in ("seaair.orchestrator", "seaair.agents", "seaair.reports"):
        if module == prefix or module.startswith(prefix + "."):
            return LAYER[prefix]
    return LAYER["seaair"]


GRAPH = {m: imports_of(m, p) for m, p in sources().items()}


def test_the_source_folders_are_what_the_layers_name():
    assert {"seaair.orchestrator.master", "seaair.agents.maddpg", "seaair.reports", "seaair.cli",
            "seaair.runs"} <= set(GRAPH)
    assert "seaair.orchestrator.trace" in GRAPH["seaair.agents.train"]  # the parser sees real imports


@pytest.mark.parametrize("module", sorted(GRAPH))
def test_no_library_imports_a_layer_above_it(module):
    above = sorted(m for m in GRAPH[module] if layer(m) > layer(module))
    assert not above, f"{module} imports {above}, a layer above it (orchestrator < agents < reports < seaair)"


def test_the_baselines_do_not_import_the_hybrid():
    for module, deps in GRAPH.items():
        if module.startswith("seaair.agents.baselines"):
            assert "seaair.agents.hybrid" not in deps, module


def test_there_are_no_import_cycles():
    # Package __init__ files import their own modules (re-exports): an edge into a package's own
    # __init__ from inside it is how Python loads it, not a cycle.
    def edges(m: str) -> set[str]:
        return {d for d in GRAPH[m] if not (m.startswith(d + ".") and d != "seaair")} - {m}

    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(edges(m)):
            if state.get(d) == 1:
                cycle = stack[stack.index(d):] + [d]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)


def test_importing_the_libraries_loads_nothing_above_them():
    code = ("import sys, seaair.orchestrator.envs, seaair.orchestrator.runner, seaair.orchestrator.simulate; "
            "bad = sorted(m for m in sys.modules if m.startswith(('seaair.agents', 'seaair.reports', 'seaair.cli',"
            " 'seaair.runs', 'seaair.batch'))); print(bad); sys.exit(1 if bad else 0)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    code = code.replace("seaair.orchestrator.envs, seaair.orchestrator.runner, seaair.orchestrator.simulate",
                        "seaair.agents.policy, seaair.agents.train").replace("'seaair.agents', ", "")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 0, proc.stdout + proc.stderr
