"""Reports of stored studies: ranked tables, schedule tables, Pareto and CP/ZMP figures."""

from workbench.report.build import write_report

__all__ = ["write_report"]
