"""One status vocabulary for every stage, with the groups batch code asks about."""

from __future__ import annotations

from enum import Enum


class Status(str, Enum):
    OPTIMAL = "optimal"
    """Solver converged to its tolerances."""
    ACCEPTABLE = "acceptable"
    """Solver stopped at a reduced tolerance, or an SCP stopped on its iteration cap."""
    ITERATION_LIMIT = "iteration_limit"
    """Stopped on the iteration cap with an iterate that may violate constraints."""
    INFEASIBLE = "infeasible"
    """The solver reports the (sub)problem infeasible."""
    FAILED = "failed"
    """Numerical or internal failure."""
    FALLBACK = "fallback"
    """The stage failed and carries the best earlier stage's track."""
    SKIPPED = "skipped"
    """Not run."""

    @property
    def has_solution(self) -> bool:
        return self in (Status.OPTIMAL, Status.ACCEPTABLE)


#: Ipopt return_status strings (CasADi stats()["return_status"]) to our statuses.
IPOPT_STATUS = {
    "Solve_Succeeded": Status.OPTIMAL,
    "Solved_To_Acceptable_Level": Status.ACCEPTABLE,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Maximum_Iterations_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_CpuTime_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_WallTime_Exceeded": Status.ITERATION_LIMIT,
    "Restoration_Failed": Status.FAILED,
    "Error_In_Step_Computation": Status.FAILED,
    "Not_Enough_Degrees_Of_Freedom": Status.FAILED,
    "Invalid_Number_Detected": Status.FAILED,
    "Search_Direction_Becomes_Too_Small": Status.ACCEPTABLE,
    "Diverging_Iterates": Status.FAILED,
}


def from_ipopt(return_status: str) -> Status:
    return IPOPT_STATUS.get(return_status, Status.FAILED)


def from_cvxpy(status: str) -> Status:
    """cvxpy's status strings ('optimal', 'optimal_inaccurate', 'infeasible', ...)."""
    if status == "optimal":
        return Status.OPTIMAL
    if status == "optimal_inaccurate":
        return Status.ACCEPTABLE
    if status in ("infeasible", "infeasible_inaccurate"):
        return Status.INFEASIBLE
    return Status.FAILED
