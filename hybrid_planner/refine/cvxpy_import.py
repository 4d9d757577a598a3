"""cvxpy, imported without loading scipy.stats or scipy.optimize.

cvxpy 1.9 runs `from scipy.stats import entropy` when it loads, for one atom
(`quantum_rel_entr`) the convex stage never builds. Loading scipy.stats costs more than the
rest of cvxpy (0.35 s on a 2-core Intel Xeon, about 1 s on a 2-core AMD EPYC: it formats
the docstring of every distribution), which is a third of the `plan` command's fixed cost.
It also imports scipy.optimize while it lists the installed solvers, only to learn that its
SCIPY (linprog) interface could run, which the convex stage never asks for: another 0.1 to
0.2 s on a 2-core AMD EPYC.

While cvxpy loads, `scipy.stats` and `scipy.optimize` are stand-in modules: the first's
`entropy` imports the real function on its first call, and every other attribute of either
comes from the real module (so a cvxpy release that asks for more still gets the real thing,
only slower). The stand-ins leave `sys.modules` as soon as cvxpy is loaded, so anyone who
imports either later gets the real module.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
import types


#: The scipy modules stood in for while cvxpy loads.
STOOD_IN = ("scipy.stats", "scipy.optimize")


def _real(name: str):
    if isinstance(sys.modules.get(name), _StandIn):
        del sys.modules[name]
    return importlib.import_module(name)


class _StandIn(types.ModuleType):
    def __getattr__(self, name):  # called only for names the stand-in does not define
        if name.startswith("__"):  # import-system probes (__file__, __all__, ...)
            raise AttributeError(name)
        return getattr(_real(self.__name__), name)


def _entropy(*args, **kwargs):
    return _real("scipy.stats").entropy(*args, **kwargs)


def load_cvxpy():
    """Import cvxpy (once) and return it."""
    if "cvxpy" in sys.modules or any(name in sys.modules for name in STOOD_IN):
        import cvxpy

        return cvxpy
    stand_ins = {}
    for name in STOOD_IN:
        stand_in = _StandIn(name)
        # scipy's other packages import private submodules (scipy.stats._warnings_errors
        # ...); with the package's path they load on their own, and the real module reuses
        # them.
        stand_in.__path__ = list(importlib.util.find_spec(name).submodule_search_locations)
        stand_ins[name] = stand_in
    stand_ins["scipy.stats"].entropy = _entropy
    sys.modules.update(stand_ins)
    try:
        import cvxpy
    finally:
        for name, stand_in in stand_ins.items():
            if sys.modules.get(name) is stand_in:
                del sys.modules[name]
    return cvxpy
