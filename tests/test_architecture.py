"""Imports point down the flow only; heavy backends stay inside the module that needs them."""

import ast
import subprocess
import sys
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "hybrid_planner"


def imports_of(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolve against the file's package
                pkg = path.relative_to(PKG.parent).with_suffix("").parts[:-1]
                pkg = pkg[: len(pkg) - node.level + 1]
                base = ".".join([*pkg, base]) if base else ".".join(pkg)
            out.add(base)
    return out


def module_files(sub: str) -> list[Path]:
    p = PKG / sub
    return sorted(p.rglob("*.py")) if p.is_dir() else [p.with_suffix(".py")]


def test_import_resolution_sees_relative_imports():
    # The checks below are only as good as this parser: it must see pipeline -> search.
    assert "hybrid_planner.search" in imports_of(PKG / "pipeline.py")
    assert "hybrid_planner.cost" in imports_of(PKG / "search" / "common.py")


def test_stages_do_not_import_later_stages():
    rules = {
        "scenario": ("hybrid_planner.search", "hybrid_planner.refine", "hybrid_planner.pipeline",
                     "hybrid_planner.report", "hybrid_planner.batch", "hybrid_planner.cli"),
        "cost": ("hybrid_planner.search", "hybrid_planner.refine", "hybrid_planner.pipeline"),
        "search": ("hybrid_planner.refine", "hybrid_planner.pipeline", "hybrid_planner.report",
                   "hybrid_planner.audit", "hybrid_planner.batch"),
        "refine": ("hybrid_planner.search", "hybrid_planner.pipeline", "hybrid_planner.report",
                   "hybrid_planner.batch"),
        "audit": ("hybrid_planner.refine", "hybrid_planner.search", "hybrid_planner.cost",
                  "hybrid_planner.geometry", "cvxpy", "casadi", "clarabel"),
        # The model and the ground below the stages: they plan nothing.
        "schema": ("hybrid_planner.scenario", "hybrid_planner.terrain",
                   "hybrid_planner.geometry", "hybrid_planner.refine"),
        "terrain": ("hybrid_planner.geometry", "hybrid_planner.refine", "hybrid_planner.search",
                    "hybrid_planner.audit", "hybrid_planner.pipeline", "hybrid_planner.scenario"),
        "geometry": ("hybrid_planner.refine", "hybrid_planner.search", "hybrid_planner.cost",
                     "hybrid_planner.audit", "hybrid_planner.pipeline", "hybrid_planner.report"),
    }
    for sub, forbidden in rules.items():
        for f in module_files(sub):
            bad = {m for m in imports_of(f) if m.startswith(forbidden)}
            assert not bad, f"{f.relative_to(PKG)} imports {bad}"


def test_convex_and_nlp_do_not_import_each_other():
    assert not any(m.endswith("refine.nlp") for m in imports_of(PKG / "refine" / "convex.py"))
    assert not any(m.endswith("refine.convex") for m in imports_of(PKG / "refine" / "nlp.py"))


def test_heavy_backends_load_only_when_needed():
    code = ("import sys, hybrid_planner.cli, hybrid_planner.scenario, hybrid_planner.search, "
            "hybrid_planner.audit, hybrid_planner.pipeline; "
            "print(sorted(m for m in ('cvxpy', 'casadi', 'matplotlib', 'dask', 'pyproj') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def _module_name(path: Path) -> str:
    parts = path.relative_to(PKG.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def import_graph() -> dict[str, set[str]]:
    """Every module of the package -> the package's modules it imports, at the top or inside
    a function alike; `from . import x` imports the submodule x where there is one (and then
    not the package's face)."""
    files = {_module_name(f): f for f in PKG.rglob("*.py")}
    graph = {}
    for name, f in files.items():
        found = set()
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Import):
                found |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                base = imports_of_node(f, node)
                subs = {f"{base}.{a.name}" for a in node.names} & files.keys()
                found |= subs if len(subs) == len(node.names) else {base, *subs}
        graph[name] = (found & files.keys()) - {name}
    return graph


def imports_of_node(path: Path, node: ast.ImportFrom) -> str:
    base = node.module or ""
    if node.level:
        pkg = path.relative_to(PKG.parent).with_suffix("").parts[:-1]
        pkg = pkg[: len(pkg) - node.level + 1]
        base = ".".join([*pkg, base]) if base else ".".join(pkg)
    return base


def circles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_circle_finder_finds_a_circle():
    # The check below is only as good as this: a loop through a function-level import counts.
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    graph = import_graph()
    assert "hybrid_planner.report.figures" in graph["hybrid_planner.report.sidework"]
    assert "hybrid_planner.geofiles" in graph["hybrid_planner.loading"]


def test_no_import_circle():
    # Function-level imports included: they keep the heavy backends out of start-up, and
    # must not hide a loop (five did: scenario <-> geofiles, io -> scenario, kernel <-> cost).
    assert circles(import_graph()) == []


def test_moved_names_keep_their_old_path():
    from hybrid_planner import loading, scenario

    assert scenario.load_scenario is loading.load_scenario
    from hybrid_planner import export
    from hybrid_planner.commands import export as export_command

    assert export.run_export_cli is export_command.run_export_cli


def test_library_modules_do_not_print():
    # The command line's printing lives in cli.py and commands/ (and the reports' writers);
    # the export library does not print: what it refuses, it raises.
    assert "print(" not in (PKG / "export.py").read_text()


def test_no_function_reaches_80_lines():
    # Functions that read alone (issue 26): split by job where one grows past this.
    long = []
    for path in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                lines = node.end_lineno - node.lineno + 1
                if lines >= 80:
                    long.append(f"{path.relative_to(PKG)}:{node.name} ({lines} lines)")
    assert not long, long
