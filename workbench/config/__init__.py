"""Configuration: schedule tables and families, designs (typed, frozen sections), scenarios.

Imports only `workbench.model` (and the base modules `errors`, `tomlio`); never a solver.
"""

from .design import KEYS, Design
from .plugins import QP_PLUGINS
from .scenario import Push, Scenario
from .schedule import Schedule, load_schedule, named_tables

__all__ = ["KEYS", "QP_PLUGINS", "Design", "Push", "Scenario", "Schedule", "load_schedule",
           "named_tables"]
