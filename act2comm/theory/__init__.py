"""Theory of the action-state channel: the average-reward optimum and C(V) (Sec. 4)."""

from act2comm.theory.capacity import (
    SOLVERS,
    CapacityPoint,
    InfeasibleRewardError,
    capacity,
    capacity_curve,
    mi_gradient,
    mutual_information,
)
from act2comm.theory.optimum import Optimum, solve_optimum

__all__ = [
    "SOLVERS",
    "CapacityPoint",
    "InfeasibleRewardError",
    "Optimum",
    "capacity",
    "capacity_curve",
    "mi_gradient",
    "mutual_information",
    "solve_optimum",
]
