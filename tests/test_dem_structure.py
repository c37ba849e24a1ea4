"""The import structure of granflow/dem/ (docs/dem.md#implementation-and-speed): the physics
core does not import the parallel machinery, which imports no physics; the checkpoint is a
plain save/load that imports nothing of the DEM; the driver is one chain without cycles."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

DEM = Path(__file__).resolve().parents[1] / "granflow" / "dem"
PHYSICS = ("state", "geometry", "contact", "neighbours", "wall", "diagnostics", "integrate")
PARALLEL = ("parallel.ranges", "parallel.sync", "parallel.schedule", "parallel.governor")


def _loaded_by(module: str) -> list[str]:
    """The granflow.dem modules a fresh interpreter holds after importing ``module``."""
    code = (
        f"import sys, granflow.dem.{module}; "
        "print(' '.join(m[len('granflow.dem.'):] for m in sys.modules "
        "if m.startswith('granflow.dem.')))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    return proc.stdout.split()


@pytest.mark.parametrize("module", PHYSICS)
def test_the_physics_does_not_import_the_parallel_machinery(module):
    assert not [m for m in _loaded_by(module) if m.startswith("parallel")]


@pytest.mark.parametrize("module", PARALLEL)
def test_the_parallel_machinery_imports_no_physics(module):
    assert set(_loaded_by(module)) <= {"parallel", *PARALLEL}


def test_the_checkpoint_imports_nothing_of_the_dem():
    assert _loaded_by("checkpoint") == ["checkpoint"]


def _imports() -> dict[str, set[str]]:
    """Module -> the granflow.dem modules it imports at module level."""
    graph = {}
    for path in DEM.rglob("*.py"):
        name = ".".join(path.relative_to(DEM).with_suffix("").parts)
        deps = set()
        for node in ast.parse(path.read_text()).body:
            if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("granflow.dem"):
                if node.module == "granflow.dem":
                    deps |= {a.name for a in node.names}
                else:
                    deps.add(node.module[len("granflow.dem.") :])
        graph[name] = deps
    return graph


def test_the_module_imports_have_no_cycle():
    graph = _imports()
    done, path = set(), []

    def visit(m):
        assert m not in path, f"import cycle: {' -> '.join([*path, m])}"
        if m in done:
            return
        path.append(m)
        for d in graph.get(m, ()):
            visit(d)
        path.pop()
        done.add(m)

    for m in graph:
        visit(m)
    # the driver's chain: cli -> runner -> {simulation, checkpoint}
    assert {"simulation", "checkpoint"} <= graph["runner"]
    assert not graph["simulation"] & {"runner", "checkpoint", "cli"}
