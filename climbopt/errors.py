"""Errors with a field name, so that every message tells the user what to change."""

from __future__ import annotations


class SpecError(ValueError):
    """Bad input: a malformed spec, an unknown plugin, a non-physical parameter.

    ``field`` is the dotted spec path (``limits.power_max``); the CLI exits 2 on it.
    """

    def __init__(self, field: str, message: str):
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")
