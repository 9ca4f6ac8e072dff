"""The import layers: no circles in either package (type-only imports included), and the
contracts in pyproject.toml hold and do catch a lower stage importing a higher one."""

import shutil
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def strongly_connected(edges: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's components of a directed graph, those of more than one node or with a self-loop."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in edges.get(node, ()):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1 or node in edges.get(node, ()):
                found.append(sorted(component))

    for node in list(edges):
        if node not in index:
            visit(node)
    return found


def import_edges(package: str, depth: int) -> dict[str, set[str]]:
    """Who imports whom inside ``package``, modules cut to their first ``depth`` dotted parts;
    imports under ``if TYPE_CHECKING:`` count: a circle of them is a circle of the design."""
    graph = grimp.build_graph(package, exclude_type_checking_imports=False)
    edges: dict[str, set[str]] = {}
    for module in graph.modules:
        source = ".".join(module.split(".")[:depth])
        for imported in graph.find_modules_directly_imported_by(module):
            target = ".".join(imported.split(".")[:depth])
            if target != source or depth > 2:
                edges.setdefault(source, set()).add(target)
    return edges


def test_the_cycle_finder_finds_a_circle():
    assert strongly_connected({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert strongly_connected({"a": {"b"}, "b": set()}) == []


@pytest.mark.parametrize("package", ["agent", "lettuce_mj"])
@pytest.mark.parametrize("depth", [2, 9], ids=["sub-packages", "modules"])
def test_no_import_circles(package, depth):
    assert strongly_connected(import_edges(package, depth)) == []


def lint_imports(cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [str(LINT_IMPORTS), "--no-cache"],
        cwd=cwd,
        env={"PYTHONPATH": str(cwd), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_the_import_contracts_hold():
    result = lint_imports(ROOT)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "4 kept, 0 broken" in result.stdout


@pytest.mark.parametrize(
    ("module", "line", "contract"),
    [
        ("agent/networks/models.py", "import agent.runs.config", "agent layers BROKEN"),
        ("lettuce_mj/sim/gantry.py", "import lettuce_mj.viewing.recording", "lettuce_mj layers BROKEN"),
        ("agent/learner/loop.py", "import lettuce_mj.sim.gantry", "run_inputs BROKEN"),
    ],
)
def test_the_contracts_catch_an_import_against_the_layers(tmp_path, module, line, contract):
    for part in ("agent", "lettuce_mj"):
        shutil.copytree(ROOT / part, tmp_path / part, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path)
    with open(tmp_path / module, "a") as source:
        source.write(f"\n{line}  # an import against the layers\n")
    result = lint_imports(tmp_path)
    assert result.returncode != 0
    assert contract in result.stdout
