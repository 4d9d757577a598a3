"""hybrid_planner: flyable UAV tracks through threat zones, no-fly zones and geofences.

Scenario -> cost model -> global search (Gradient PSO, PSO, GA) -> convex stage (cvxpy/Clarabel)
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

from importlib import import_module

__version__ = "0.1.0"

#: Public name -> the module that defines it.
_EXPORTS = {
    "load_scenario": "loading",
    "Scenario": "scenario",
    "plan": "pipeline",
    "PlanSettings": "pipeline",
    "PlanResult": "results",
    "Planner": "planner",
    "audit_track": "audit",
    "run_search": "search",
    "export_track": "export",
    "Status": "status",
    "InputError": "errors",
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
        globals()[name] = value  # later lookups skip this function
        return value
    raise AttributeError(f"module 'hybrid_planner' has no attribute {name!r}")


def __dir__() -> list[str]:
    return __all__
