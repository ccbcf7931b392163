"""The library's one error for bad user input (files, arrays, parameters, devices).

Every entry point (CLI, service, library) reports it the same way: ``code`` is a stable
machine-readable reason, ``message`` says what is wrong and names the input.
"""

from __future__ import annotations


class InputError(ValueError):
    """Bad user input. ``code`` is a stable machine-readable reason."""

    def __init__(self, code: str, message: str):
        super().__init__(message)
        self.code = code
        self.message = message
