"""The workbench's own errors, under one base class `WorkbenchError`.

Every user-facing format (study, schedule, model TOML) reports a problem as a `SpecError` naming
the file, the key and what was expected; the command line prints ``str(err)`` as one line and
exits with status 2 (bad input). A failing tool (`workbench.codegen.BuildError`: no compiler, a
package that does not build) is a `WorkbenchError` of status 2 too. Anything else that escapes a
command is an internal error: one line, the traceback written to a file, status 3
(`workbench.cli`); a job that fails inside a study is a result (status 1), not an error.
"""

from __future__ import annotations


class WorkbenchError(Exception):
    """Base class of the errors the workbench raises on purpose; ``exit_status`` is the
    command line's status for it."""

    exit_status = 3


class SpecError(WorkbenchError, ValueError):
    """Malformed or inconsistent user input.

    Args:
        source: the file (or other origin) the input came from.
        key: the dotted key inside that file.
        expected: what a valid value looks like.
        got: the offending value, if there is one.
    """

    exit_status = 2

    def __init__(self, source: object, key: str, expected: str, got: object = None):
        self.source = str(source)
        self.key = key
        self.expected = expected
        self.got = got
        msg = f"{self.source}: {key}: expected {expected}"
        if got is not None:
            msg += f", got {got!r}"
        super().__init__(msg)

    def __reduce__(self):
        return (SpecError, (self.source, self.key, self.expected, self.got))
