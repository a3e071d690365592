"""Motion planning by planner name (BiTRRT from a compiled OMPL 1.5 binding, RRTConnect from the ompl wheel)."""

from simulation.planning.errors import PlannerUnavailable, UnknownPlanner
from simulation.planning.planners import PLANNERS, PlanResult, bitrrt_available, plan

__all__ = ["PLANNERS", "PlanResult", "PlannerUnavailable", "UnknownPlanner", "bitrrt_available", "plan"]
