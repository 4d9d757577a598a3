"""Coarse global searches behind one front door, `run_search`.

Every algorithm is an `Optimizer`: (problem, settings, rng) -> SearchResult, registered in
ALGORITHMS. Peers (CMA-ES, differential evolution) live in `peers` and are registered there
only when their optional packages import.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..model.scenario import Scenario
from ..registry import ALGORITHMS as NAMES
from ..space.track import make_encoding
from . import peers
from .common import Optimizer, Problem, SearchResult, SearchSettings, convergence_generation
from .ga import ga
from .swarm import gpso, pso

ALGORITHMS: dict[str, Optimizer] = {"gpso": gpso, "pso": pso, "ga": ga}


def optimizer(name: str) -> Optimizer:
    """The implementation of a registered algorithm (hybrid_planner.registry.ALGORITHMS)."""
    if name not in NAMES:
        raise KeyError(f"unknown algorithm {name!r} (known: {', '.join(NAMES)})")
    if name in ALGORITHMS:
        return ALGORITHMS[name]

    return peers.PEERS[name]


def parse_algorithms(text: str, option: str = "--algorithms") -> list[str]:
    """A comma list of algorithm names: each known, none twice, at least one."""
    names = list(dict.fromkeys(a.strip() for a in text.split(",") if a.strip()))
    if not names:
        raise InputError(option, "", f"names no algorithm (got {text!r}); e.g. gpso,pso,ga")
    for name in names:
        try:
            optimizer(name)
        except KeyError as exc:
            raise InputError(option, name, str(exc).strip("'\"")) from None
    return names


def settings_for(scenario: Scenario, **overrides: object) -> SearchSettings:
    p = scenario.planner
    return SearchSettings(swarm=p.swarm, iterations=p.iterations).replace(**overrides)


def run_search(scenario: Scenario, algorithm: str | None = None, seed: int = 1,
               settings: SearchSettings | None = None, encoding: str | None = None) -> SearchResult:
    """Run one coarse search on a scenario; the seed fixes every random draw.

    Parameters
    ----------
    scenario : Scenario
    algorithm : str, optional
        A name of ``hybrid_planner.registry.ALGORITHMS`` (default: the scenario's).
    seed : int
    settings : SearchSettings, optional
        Swarm size, generations, ... (default: the scenario's ``[planner]``).

    Examples
    --------
    >>> import hybrid_planner as hp
    >>> r = hp.run_search(hp.load_scenario(), "gpso", seed=1)
    >>> r.success, r.evaluations <= 200 * 250
    (True, True)
    """
    name = algorithm or scenario.planner.algorithm
    problem = Problem(scenario, make_encoding(scenario, encoding))
    rng = np.random.default_rng(seed)
    return optimizer(name)(problem, settings or settings_for(scenario), rng)


__all__ = ["ALGORITHMS", "Optimizer", "Problem", "SearchResult", "SearchSettings",
           "convergence_generation", "optimizer", "parse_algorithms", "run_search", "settings_for"]
