"""Reports of stored studies: ranked tables, schedule tables, Pareto and CP/ZMP figures.

`write_report` is imported when first used (it brings matplotlib): the command line reads its
options, and `workbench run` starts its workers, without paying for the plotting library."""

__all__ = ["write_report"]


def __getattr__(name: str):
    if name == "write_report":
        from workbench.report.build import write_report

        return write_report
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
