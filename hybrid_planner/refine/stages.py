"""The refinement stages as objects the pipeline picks by what they accept (cvxpy's reductions
are the model: `accepts`, then `apply`). Each stage of registry.REFINE_STAGES names its
solvers here, in the order they are asked; the first that accepts a problem runs it. The
2-D and terrain solvers stand side by side and never call each other.

The solver functions are looked up on their modules at each call, where a test can stand in
for one."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..registry import REFINE_STAGES
from . import convex, nlp
from .common import RefineProblem, StageResult
from .convex import ConvexSettings
from .nlp import NlpSettings

__all__ = ["ConvexSettings", "NlpSettings", "PlanarConvex", "TerrainConvex", "PlanarNlp",
           "TerrainNlp", "solver_for", "run_stage", "convex_stage", "nlp_stage"]


@dataclass(frozen=True)
class PlanarConvex:
    """Sequential convex programming on the horizontal track (over terrain its track gets the
    exact profile after)."""

    label: str = "convex (2-D)"

    def accepts(self, problem: RefineProblem, settings: ConvexSettings) -> bool:
        return problem.terrain is None or not settings.terrain

    def apply(self, problem: RefineProblem, nodes: np.ndarray, settings: ConvexSettings,
              fixed: tuple[int, ...] = ()) -> StageResult:
        if fixed:
            raise ValueError("the convex stage holds no via nodes")
        return convex.refine_convex(problem, nodes, settings)


@dataclass(frozen=True)
class TerrainConvex:
    """The convex stage with the terrain linearised round the track (`--convex-terrain`)."""

    label: str = "convex (terrain-linearised)"

    def accepts(self, problem: RefineProblem, settings: ConvexSettings) -> bool:
        return problem.terrain is not None and settings.terrain

    def apply(self, problem: RefineProblem, nodes: np.ndarray, settings: ConvexSettings,
              fixed: tuple[int, ...] = ()) -> StageResult:
        if fixed:
            raise ValueError("the convex stage holds no via nodes")
        from .convex3d import refine_convex3d  # cvxpy: loaded only for this stage

        return refine_convex3d(problem, nodes)


@dataclass(frozen=True)
class PlanarNlp:
    """The exact nonconvex problem in x and y (CasADi + Ipopt); via nodes may be held."""

    label: str = "NLP (2-D)"

    def accepts(self, problem: RefineProblem, settings: NlpSettings) -> bool:
        return problem.terrain is None

    def apply(self, problem: RefineProblem, nodes: np.ndarray, settings: NlpSettings,
              fixed: tuple[int, ...] = ()) -> StageResult:
        return nlp.refine_nlp(problem, nodes, settings, fixed)


@dataclass(frozen=True)
class TerrainNlp:
    """The exact problem in x, y and z at once over the terrain."""

    label: str = "NLP (terrain)"

    def accepts(self, problem: RefineProblem, settings: NlpSettings) -> bool:
        return problem.terrain is not None

    def apply(self, problem: RefineProblem, nodes: np.ndarray, settings: NlpSettings,
              fixed: tuple[int, ...] = ()) -> StageResult:
        from .nlp3d import refine_nlp3d

        if fixed:
            raise ValueError("the terrain NLP holds no via nodes (each leg is planned alone)")
        return refine_nlp3d(problem, nodes, settings)


def solver_for(name: str, problem: RefineProblem, settings=None):
    """The first solver of registry stage `name` that accepts the problem (with `settings`,
    or the stage's defaults), and the settings it runs with. ValueError where none does."""
    spec = REFINE_STAGES[name]
    settings = settings if settings is not None else globals()[spec.settings]()
    for solver_name in spec.solvers:
        solver = globals()[solver_name]()
        if solver.accepts(problem, settings):
            return solver, settings
    raise ValueError(f"no solver of the {name} stage accepts this problem "
                     f"(tried {', '.join(spec.solvers)})")


def run_stage(name: str, problem: RefineProblem, nodes: np.ndarray, settings=None,
              fixed: tuple[int, ...] = ()) -> StageResult:
    """Registry stage `name` on `nodes`: its solver that accepts the problem, applied."""
    solver, settings = solver_for(name, problem, settings)
    return solver.apply(problem, nodes, settings, fixed)


def convex_stage(problem: RefineProblem, nodes: np.ndarray,
                 settings: ConvexSettings = ConvexSettings()) -> StageResult:
    """The convex stage (`run_stage("convex", ...)`)."""
    return run_stage("convex", problem, nodes, settings)


def nlp_stage(problem: RefineProblem, nodes: np.ndarray,
              settings: NlpSettings = NlpSettings()) -> StageResult:
    """The NLP stage (`run_stage("refined", ...)`)."""
    return run_stage("refined", problem, nodes, settings)
