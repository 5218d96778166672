"""Errors raised on bad user input.

Every user-facing format (study, schedule, model TOML) reports a problem as a `SpecError` naming
the file, the key and what was expected; the command line prints ``str(err)`` as one line and
exits with status 2.
"""

from __future__ import annotations


class SpecError(ValueError):
    """Malformed or inconsistent user input.

    Args:
        source: the file (or other origin) the input came from.
        key: the dotted key inside that file.
        expected: what a valid value looks like.
        got: the offending value, if there is one.
    """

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
