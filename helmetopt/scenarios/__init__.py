"""Impact scenarios: a head, a pad and a test condition."""

from .drop import DropImpact, DropSummary, DropTrajectory, summarise
