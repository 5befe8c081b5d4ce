"""The import contract of geocage.verify: it stays independent of the planner.

verify must import nothing from the stages that build plans (terrain, reach,
cage, cover, fleet, capture, plan, simulate, export, report, cli), so that a
fault in them shows up as a failed check; and its own modules import one way
(no cycle, e.g. the old voxels <-> flood circle).
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VERIFY = ROOT / "geocage" / "verify"
PLANNER = (
    "terrain",
    "reach",
    "cage",
    "cover",
    "fleet",
    "capture",
    "plan",
    "simulate",
    "export",
    "report",
    "cli",
)
ALLOWED = {"geocage.errors"}


def _imports(path: Path) -> set[str]:
    """Every module a file imports, at any depth of its code (lazy imports included)."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


def test_verify_imports_only_errors_and_itself():
    for path in VERIFY.glob("*.py"):
        ours = {m for m in _imports(path) if m == "geocage" or m.startswith("geocage.")}
        bad = {m for m in ours if m not in ALLOWED and not m.startswith("geocage.verify")}
        assert not bad, f"{path.name} imports {sorted(bad)}"


def test_verify_modules_import_one_way():
    graph = {
        p.stem: {m.rsplit(".", 1)[-1] for m in _imports(p) if m.startswith("geocage.verify.")}
        for p in VERIFY.glob("*.py")
        if p.stem != "__init__"
    }
    state: dict[str, int] = {}

    def visit(node: str, trail: tuple[str, ...]) -> None:
        state[node] = 1
        for nxt in graph.get(node, ()):
            assert state.get(nxt) != 1, f"import cycle: {' -> '.join((*trail, node, nxt))}"
            if nxt not in state:
                visit(nxt, (*trail, node))
        state[node] = 2

    for node in graph:
        if node not in state:
            visit(node, ())


def test_a_verify_run_loads_no_planner_module(tmp_path):
    """Run verify on a hand-built plan in a fresh interpreter and list the geocage modules it loaded."""
    code = f"""
import sys
sys.path.insert(0, {str(ROOT / "tests")!r})
from test_verify import ring_scenario, write_plan
from pathlib import Path
import geocage.verify as v
tmp = Path({str(tmp_path)!r})
tif, stations, area, line, sighting = ring_scenario(tmp)
folder = write_plan(tmp / "plan", tif, stations, area, cage_line=line, sighting_xyz=sighting)
result = v.verify_plan(folder)
assert result.closed, result.message
print(" ".join(sorted(m for m in sys.modules if m.startswith("geocage."))))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    loaded = out.stdout.split()
    assert "geocage.verify.check" in loaded
    stages = [m for m in loaded if m.split(".")[1] in PLANNER]
    assert not stages, stages
