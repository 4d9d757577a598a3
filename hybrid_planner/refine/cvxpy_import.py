"""cvxpy, imported without loading scipy.stats.

cvxpy 1.9 runs `from scipy.stats import entropy` when it loads, for one atom
(`quantum_rel_entr`) the convex stage never builds. Loading scipy.stats costs more than the
rest of cvxpy (0.35 s on a 2-core Intel Xeon, about 1 s on a 2-core AMD EPYC: it formats
the docstring of every distribution), which is a third of the `plan` command's fixed cost.

While cvxpy loads, `scipy.stats` is a stand-in module whose `entropy` imports the real
function on its first call, and whose every other attribute comes from the real module (so
a cvxpy release that asks for more still gets the real thing, only slower). The stand-in
leaves `sys.modules` as soon as cvxpy is loaded, so anyone who imports scipy.stats later
gets the real module.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types


def _real_stats():
    if isinstance(sys.modules.get("scipy.stats"), _StandIn):
        del sys.modules["scipy.stats"]
    return importlib.import_module("scipy.stats")


class _StandIn(types.ModuleType):
    def __getattr__(self, name):  # called only for names the stand-in does not define
        if name.startswith("__"):  # import-system probes (__file__, __all__, ...)
            raise AttributeError(name)
        return getattr(_real_stats(), name)


def _entropy(*args, **kwargs):
    return _real_stats().entropy(*args, **kwargs)


def load_cvxpy():
    """Import cvxpy (once) and return it."""
    if "cvxpy" in sys.modules or "scipy.stats" in sys.modules:
        import cvxpy

        return cvxpy
    stand_in = _StandIn("scipy.stats")
    stand_in.entropy = _entropy
    # scipy.optimize and scipy.spatial import private submodules (scipy.stats._warnings_errors
    # ...); with the package's path they load on their own, and the real scipy.stats reuses them.
    stand_in.__path__ = list(importlib.util.find_spec("scipy.stats").submodule_search_locations)
    sys.modules["scipy.stats"] = stand_in
    try:
        import cvxpy
    finally:
        if sys.modules.get("scipy.stats") is stand_in:
            del sys.modules["scipy.stats"]
    return cvxpy
