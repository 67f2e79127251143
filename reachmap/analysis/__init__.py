"""What a map says and whether to trust it: the CAPM problem type (paper IV-C), independent
re-checks of every witness with Pinocchio and coal, and estimates of what a build missed."""

from reachmap.analysis.problem_types import ProblemType, classify

__all__ = ["ProblemType", "classify"]
