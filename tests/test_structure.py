"""Package structure: imports flow one way along the pipeline, with no cycles (function-local
imports included, since they hide cycles as well as module-level ones do)."""
import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "exojax"
# pipeline stage of each subpackage; a module may import its own stage or an earlier one
STAGE = {"": 0, "io": 0, "human": 1, "exo": 2, "muscles": 3, "studies": 4, "report": 5, "cli": 6}


def _module_name(path):
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _stage(module):
    parts = module.split(".")
    return STAGE[parts[1]] if len(parts) > 2 or (len(parts) == 2 and parts[1] in STAGE) else 0


def import_graph():
    mods = {_module_name(p): p for p in PKG.rglob("*.py")}
    graph = {}
    for name, path in mods.items():
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            else:
                continue
            deps |= {t for t in targets if t in mods and t != name}
        graph[name] = deps
    return graph


def test_graph_sees_the_package():
    g = import_graph()
    assert "exojax.human.model" in g and "exojax.human.spec" in g["exojax.human.model"]
    assert "exojax.exo.hybrid" in g["exojax.studies.study"]


def test_no_import_from_a_later_stage():
    # the root package is the public facade (as optax's): it may hand out any stage's entry point
    bad = [(m, d) for m, deps in import_graph().items() if m != "exojax" for d in deps
           if d != "exojax" and _stage(d) > _stage(m)]
    assert not bad, bad


def test_no_import_cycle():
    g = import_graph()
    state = {}

    def visit(m, path):
        state[m] = 1
        for d in sorted(g[m]):
            if d == "exojax" or d.startswith(m + "."):   # package init and its own submodules
                continue
            if state.get(d) == 1:
                pytest.fail("import cycle: " + " -> ".join(path[path.index(d):] + [d]))
            if d not in state:
                visit(d, path + [d])
        state[m] = 2

    for m in sorted(g):
        if m not in state:
            visit(m, [m])
