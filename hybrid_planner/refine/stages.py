"""The refinement stages as the pipeline runs them (registry.REFINE_STAGES): each picks, by
what the problem is, the solver that accepts it (the 2-D one, or the one over terrain), so
that the solvers never call each other. The solvers are looked up on their modules at each
call, where a test can stand in for one."""

from __future__ import annotations

import numpy as np

from . import convex, nlp
from .common import RefineProblem, StageResult
from .convex import ConvexSettings
from .nlp import NlpSettings

__all__ = ["ConvexSettings", "NlpSettings", "convex_stage", "nlp_stage"]


def convex_stage(problem: RefineProblem, nodes: np.ndarray,
                 settings: ConvexSettings = ConvexSettings()) -> StageResult:
    """The 2-D convex stage (over terrain its track gets the exact profile after), or the
    terrain-linearised one where the settings ask for it and there is terrain."""
    if settings.terrain and problem.terrain is not None:
        from .convex3d import refine_convex3d

        return refine_convex3d(problem, nodes)
    return convex.refine_convex(problem, nodes, settings)


def nlp_stage(problem: RefineProblem, nodes: np.ndarray,
              settings: NlpSettings = NlpSettings()) -> StageResult:
    """The 2-D NLP, or over terrain the one in x, y and z at once."""
    if problem.terrain is not None:
        from .nlp3d import refine_nlp3d

        return refine_nlp3d(problem, nodes, settings)
    return nlp.refine_nlp(problem, nodes, settings)
