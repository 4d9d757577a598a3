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
    assert "hybrid_planner.search" in imports_of(PKG / "planning" / "pipeline.py")
    assert "hybrid_planner.objective.cost" in imports_of(PKG / "search" / "common.py")


#: The layers, from the ground up (issue 26; ../shared/DESIGN.md's shape): a folder (or a
#: top-level module) imports only from its own layer and the layers below it. The top-level
#: modules of the first row hold what every layer shares.
LAYERS = [
    ("errors", "tolerance", "status", "registry", "io", "native"),  # native: the C kernel, or None
    ("earth",),                      # the local frame, the terrain
    ("model",),                      # the scenario as data, its schema
    ("space", "geometry"),           # the track space, the altitude band; shapes and kernels
    ("objective",),                  # the cost J
    ("search", "refine"),            # the coarse search; the convex and NLP stages
    ("checks",),                     # the independent audit
    ("planning",),                   # plan(), via points, re-planning, results
    ("interop", "report"),           # files in and out; the reports
    ("studies",),                    # compare, batch, generated suites, SPSO
    ("cli",),                        # the command line
    ("__main__",),
]


def _layer_of(module: str) -> int | None:
    parts = module.split(".")
    if parts[0] != "hybrid_planner" or len(parts) == 1:
        return None  # another package, or the front door
    for level, names in enumerate(LAYERS):
        if parts[1] in names:
            return level
    raise AssertionError(f"{module} is in no layer of LAYERS: give it one")


def test_every_module_imports_only_from_its_layer_and_below():
    # Function-level imports count too: hiding an arrow inside a function does not lower it.
    up = []
    for module, targets in import_graph().items():
        here = _layer_of(module)
        for t in targets:
            there = _layer_of(t)
            if here is not None and there is not None and there > here:
                up.append(f"{module} -> {t}")
    assert not up, up


def test_the_layer_check_sees_an_arrow_up():
    # Only as good as its table: the audit importing a stage above it is caught.
    assert _layer_of("hybrid_planner.checks.audit") < _layer_of("hybrid_planner.planning.pipeline")
    assert _layer_of("hybrid_planner.earth.terrain.dem") < _layer_of("hybrid_planner.model.schema")


def test_the_top_level_holds_a_handful_of_modules():
    loose = sorted(p.stem for p in PKG.glob("*.py"))
    assert loose == ["__init__", "__main__", "errors", "io", "native", "registry", "status",
                     "tolerance"]


def test_old_import_paths_are_the_moved_modules():
    # Integrators' imports from before the layer folders keep working: the same module objects.
    import importlib

    from hybrid_planner import MOVED

    for old, new in MOVED.items():
        assert importlib.import_module(f"hybrid_planner.{old}") is \
            importlib.import_module(f"hybrid_planner.{new}"), old
    from hybrid_planner.terrain.dem import DemSurface
    from hybrid_planner.earth.terrain.dem import DemSurface as same

    assert DemSurface is same
    assert importlib.import_module("hybrid_planner.scenario").__spec__.name == \
        "hybrid_planner.model.scenario"


def test_the_package_imports_its_modules_by_their_own_paths():
    # The old paths (MOVED) are for integrators' code: inside the package one hides an arrow
    # from the graph these tests read (`from .. import kernel` resolves to the package's face).
    from hybrid_planner import MOVED

    old = {f"hybrid_planner.{name}" for name in MOVED}
    found = []
    for f in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.ImportFrom):
                base = imports_of_node(f, node)
                named = {base} | {f"{base}.{a.name}" for a in node.names}
            elif isinstance(node, ast.Import):
                named = {a.name for a in node.names}
            else:
                continue
            found += [f"{f.relative_to(PKG)}:{node.lineno} {m}" for m in sorted(named & old)]
    assert not found, found


def test_stages_do_not_import_later_stages():
    rules = {
        "model": ("hybrid_planner.search", "hybrid_planner.refine", "hybrid_planner.planning",
                  "hybrid_planner.report", "hybrid_planner.studies", "hybrid_planner.cli",
                  "hybrid_planner.geometry", "hybrid_planner.interop"),
        "objective": ("hybrid_planner.search", "hybrid_planner.refine", "hybrid_planner.planning"),
        "search": ("hybrid_planner.refine", "hybrid_planner.planning", "hybrid_planner.report",
                   "hybrid_planner.checks", "hybrid_planner.studies"),
        "refine": ("hybrid_planner.search", "hybrid_planner.planning", "hybrid_planner.report",
                   "hybrid_planner.studies", "hybrid_planner.checks"),
        "checks": ("hybrid_planner.refine", "hybrid_planner.search", "hybrid_planner.objective",
                   "hybrid_planner.geometry.shapes", "hybrid_planner.geometry.simplify",
                   "hybrid_planner.geometry.masking", "hybrid_planner.geometry.kernels",
                   "cvxpy", "casadi", "clarabel"),
        # The ground below the model: it plans nothing.
        "earth": ("hybrid_planner.model", "hybrid_planner.geometry", "hybrid_planner.refine",
                  "hybrid_planner.search", "hybrid_planner.checks", "hybrid_planner.planning"),
        "geometry": ("hybrid_planner.refine", "hybrid_planner.search", "hybrid_planner.objective",
                     "hybrid_planner.checks", "hybrid_planner.planning", "hybrid_planner.report"),
    }
    for sub, forbidden in rules.items():
        for f in module_files(sub):
            bad = {m for m in imports_of(f) if m.startswith(forbidden)}
            assert not bad, f"{f.relative_to(PKG)} imports {bad}"


def test_convex_and_nlp_do_not_import_each_other():
    assert not any(m.endswith("refine.nlp") for m in imports_of(PKG / "refine" / "convex.py"))
    assert not any(m.endswith("refine.convex") for m in imports_of(PKG / "refine" / "nlp.py"))


def test_heavy_backends_load_only_when_needed():
    # The static rule below is only as good as what it sees: importing the modules that
    # every command and library call goes through loads none of the lazy backends.
    code = ("import sys, hybrid_planner.cli, hybrid_planner.model.scenario, "
            "hybrid_planner.search, hybrid_planner.checks.audit, hybrid_planner.planning.pipeline, "
            "hybrid_planner.planning.planner, hybrid_planner.interop.loading, "
            "hybrid_planner.interop.export, hybrid_planner.studies.batch; "
            "from hybrid_planner.cli.commands import (audit, batch, compare, export, generate, "
            "import_, keys, plan, replan); "
            "from hybrid_planner.registry import LAZY_BACKENDS; "
            "print(sorted(m for m in LAZY_BACKENDS if m in sys.modules))")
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
        found = {m for node in ast.walk(ast.parse(f.read_text()))
                 if isinstance(node, (ast.Import, ast.ImportFrom))
                 for m in modules_named(f, node, files.keys())}
        graph[name] = (found & files.keys()) - {name}
    return graph


def modules_named(path: Path, node: ast.Import | ast.ImportFrom, files) -> list[str]:
    """What one import statement of `path` names: its modules, and for `from X import a, b`
    the submodules X.a, X.b where all are modules of the package, else X (and those that are)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    base = imports_of_node(path, node)
    subs = [f"{base}.{a.name}" for a in node.names if f"{base}.{a.name}" in files]
    return subs if len(subs) == len(node.names) else [base, *subs]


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
    assert "hybrid_planner.interop.geofiles" in graph["hybrid_planner.interop.loading"]


def test_no_import_circle():
    # Function-level imports included: they keep the heavy backends out of start-up, and
    # must not hide a loop (five did: scenario <-> geofiles, io -> scenario, kernel <-> cost).
    assert circles(import_graph()) == []


def _imports_by_place(path: Path, tree: ast.Module) -> tuple[list, list]:
    """(top, inner): the package modules or outside packages each import statement of a file
    names, at its top or inside a function (a TYPE_CHECKING block runs neither)."""
    files = {_module_name(f) for f in PKG.rglob("*.py")}
    top, inner = [], []

    def walk(node, in_function: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test):
                continue
            if isinstance(child, (ast.Import, ast.ImportFrom)):
                (inner if in_function else top).append((child.lineno,
                                                          modules_named(path, child, files)))
            walk(child, in_function or isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                          ast.Lambda)))

    walk(tree, False)
    # cvxpy is loaded through refine/cvxpy_import.load_cvxpy (which keeps scipy.optimize out):
    # a module-level call of it is an import of cvxpy.
    top += [(node.lineno, ["cvxpy"]) for node in tree.body if isinstance(node, ast.Assign)
            and isinstance(node.value, ast.Call) and getattr(node.value.func, "id", "") == "load_cvxpy"]
    return top, inner


def lazy_modules() -> set[str]:
    """The package's modules that load a lazy backend when imported (registry.LAZY_BACKENDS):
    through their own top-level imports, or their packages' faces, or the modules those load."""
    from hybrid_planner.registry import LAZY_BACKENDS

    files = {_module_name(f): f for f in PKG.rglob("*.py")}
    tops = {m: {t for _, ts in _imports_by_place(f, ast.parse(f.read_text()))[0] for t in ts}
            for m, f in files.items()}
    seen: dict[str, bool] = {}

    def loads(m: str) -> bool:
        if not m.startswith("hybrid_planner."):
            return m.split(".")[0] in LAZY_BACKENDS
        if m not in files:
            return False
        if m not in seen:
            seen[m] = False  # a module being loaded does not load itself again
            faces = [".".join(m.split(".")[:k]) for k in range(2, m.count(".") + 1)]
            seen[m] = any(loads(t) for t in tops[m]) or any(loads(f) for f in faces if f in files)
        return seen[m]

    return {m for m in files if loads(m)}


def misplaced_imports(path: Path, source: str, lazy: set[str]) -> list[str]:
    """The imports inside a function of `source` that load no lazy backend: they belong at
    the module's top."""
    from hybrid_planner.registry import LAZY_BACKENDS

    def is_lazy(t: str) -> bool:
        return t in lazy or t.split(".")[0] in LAZY_BACKENDS

    _, inner = _imports_by_place(path, ast.parse(source))
    return [f"{path.relative_to(PKG)}:{line} {', '.join(ts)}" for line, ts in inner
            if not any(is_lazy(t) for t in ts)]


def test_imports_inside_functions_are_of_lazy_backends_only():
    # Inside a function an import keeps a solver or the figures out of start-up; anything
    # else there only hides an arrow (issue 26: 343 did). The list is registry.LAZY_BACKENDS.
    lazy = lazy_modules()
    bad = [m for f in PKG.rglob("*.py") for m in misplaced_imports(f, f.read_text(), lazy)]
    assert not bad, bad


def test_the_lazy_import_rule_sees_a_light_import_inside_a_function():
    # Only as good as its classifier: a light import inside a function is caught, a backend
    # (or a module that loads one at its top) is not, and nor is a TYPE_CHECKING block.
    lazy = lazy_modules()
    assert {"hybrid_planner.refine.nlp", "hybrid_planner.refine.convex3d",
            "hybrid_planner.report.figures"} <= lazy
    assert "hybrid_planner.planning.pipeline" not in lazy
    source = ("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    from ..io import write_text\n"
              "def f():\n    import casadi\n    from ..refine import nlp\n"
              "    from ..io import read_text_file\n    import json\n")
    found = misplaced_imports(PKG / "planning" / "pipeline.py", source, lazy)
    assert found == ["planning/pipeline.py:7 hybrid_planner.io", "planning/pipeline.py:8 json"]


def test_every_lazy_backend_is_one_the_code_imports():
    # The list names what the code keeps out of start-up, nothing more (an import of one at a
    # module's top makes that module lazy itself, so each is loaded lazily wherever it is).
    from hybrid_planner.registry import LAZY_BACKENDS

    named = set()
    for f in PKG.rglob("*.py"):
        top, inner = _imports_by_place(f, ast.parse(f.read_text()))
        named |= {t.split(".")[0] for _, ts in top + inner for t in ts}
    assert set(LAZY_BACKENDS) <= named


def test_moved_names_keep_their_old_path():
    from hybrid_planner import loading, scenario

    assert scenario.load_scenario is loading.load_scenario
    from hybrid_planner.interop import export
    from hybrid_planner.cli.commands import export as export_command

    assert export.run_export_cli is export_command.run_export_cli


def test_library_modules_do_not_print():
    # The command line's printing lives in cli.py and commands/ (and the reports' writers);
    # the export library does not print: what it refuses, it raises.
    assert "print(" not in (PKG / "interop" / "export.py").read_text()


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
