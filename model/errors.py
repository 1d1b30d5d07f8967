"""The one error type for bad input to the model: it names the field and says how to fix it.

:class:`~model.parameters.ParameterError`, :class:`RecordError`
and :class:`~model.analysis.AnalysisError` are its kinds; a caller (the
command line, the service) catches :class:`InputError` and reports
``field`` and ``message``.
"""

from __future__ import annotations


class InputError(ValueError):
    """Invalid input. ``field``: the input at fault (a dotted path); ``message``: what is wrong and the fix."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message

    def __reduce__(self) -> tuple:
        # rebuilt from (field, message), so it crosses a process boundary (a worker pool) intact
        return (type(self), (self.field, self.message))


class AnalysisError(InputError):
    """A record cannot be analysed as asked. ``field`` names the input, ``message`` the fix."""


class RecordError(InputError):
    """An invalid record input.

    Attributes
    ----------
    field : str
        The input at fault: ``"record"`` (the file's content or size),
        ``"format"``, ``"fs_hz"``, ``"channel"``, ``"units"`` or ``"time_s"``
        (the time column of a csv record).
    message : str
        What is wrong and how to fix it.
    """
