"""hybrid_planner: flyable UAV tracks through threat zones, no-fly zones and geofences.

Scenario -> cost model -> global search (Gradient PSO, PSO, GA) -> convex stage (Clarabel)
-> NLP stage (CasADi/Ipopt) -> independent audit -> report. The names below load their module
on first use, so `import hybrid_planner` stays light.

Examples
--------
>>> import hybrid_planner as hp
>>> sc = hp.load_scenario()                 # the paper scenario
>>> planner = hp.Planner(sc)
>>> res = planner.plan(seed=1)
>>> res.final.audit.passed
True
>>> new = planner.replan(res, at=5, add=[{"name": "pop-up", "center": [600.0, 600.0],
...                                       "radius": 40.0, "strength": 1e9}])
>>> bool(new.final.audit.passed)
True
"""

import sys
from importlib import import_module
from importlib.abc import Loader, MetaPathFinder
from importlib.util import spec_from_loader

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_EXPORTS = {
    "load_scenario": "interop.loading",
    "Scenario": "model.scenario",
    "plan": "planning.pipeline",
    "PlanSettings": "planning.pipeline",
    "PlanResult": "planning.results",
    "Planner": "planning.planner",
    "audit_track": "checks.audit",
    "run_search": "search",
    "export_track": "interop.export",
    "Status": "status",
    "InputError": "errors",
}

#: Modules and packages that moved into the layer folders (issue 26), old -> new, under
#: hybrid_planner. The old paths stay importable: each is the new module itself (the same
#: object, so a monkeypatch through either path holds), and their submodules follow.
MOVED = {
    "frame": "earth.frame", "terrain": "earth.terrain",
    "schema": "model.schema", "scenario": "model.scenario",
    "kernel": "space.kernel", "altitude": "space.altitude", "track": "space.track",
    "corners": "geometry.corners", "audit": "checks.audit", "cost": "objective.cost",
    "results": "planning.results", "pipeline": "planning.pipeline", "via": "planning.via",
    "planner": "planning.planner",
    "formats": "interop.formats", "shown": "interop.shown", "trackio": "interop.trackio",
    "geofiles": "interop.geofiles", "loading": "interop.loading", "export": "interop.export",
    "progress": "report.progress",
    "compare": "studies.compare", "stats": "studies.stats", "generate": "studies.generate",
    "generate_terrain": "studies.generate_terrain", "batch": "studies.batch",
    "spso": "studies.spso", "commands": "cli.commands",
}


def _moved_to(fullname: str) -> str | None:
    head, _, rest = fullname.partition(".")
    if head != __name__ or not rest:
        return None
    first, _, tail = rest.partition(".")
    if first not in MOVED:
        return None
    return ".".join(filter(None, (__name__, MOVED[first], tail)))


class _OldPaths(MetaPathFinder, Loader):
    """Imports an old module path as the module that now lives at the new one."""

    def find_spec(self, fullname, path=None, target=None):
        new = _moved_to(fullname)
        return None if new is None else spec_from_loader(fullname, self)

    def create_module(self, spec):
        module = import_module(_moved_to(spec.name))
        self._own_spec = getattr(self, "_own_spec", {})
        self._own_spec[spec.name] = module.__spec__
        return module

    def exec_module(self, module):
        # The import system has just set the old name's spec on the module: it keeps its own.
        for old, own in list(self._own_spec.items()):
            if own.name == module.__name__:
                module.__spec__ = own
                del self._own_spec[old]


if not any(isinstance(f, _OldPaths) for f in sys.meta_path):
    sys.meta_path.insert(0, _OldPaths())

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value  # later lookups skip this function
        return value
    raise AttributeError(f"module 'hybrid_planner' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
