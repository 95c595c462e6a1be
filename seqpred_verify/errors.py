"""Errors raised by seqpred_verify.

Every error a user can trigger with bad input is an :class:`InputError`. Its message names the
argument, quotes the value, states the violated condition and says how to fix it, in the style
of diffrax::

    InputError: delays=(1.0, -0.5): every delay must be finite and > 0. Fix: pass positive delays
    (a term without delay belongs to the undelayed argument).

Verdict-producing code never raises on a failed numerical check: it returns an ``inconclusive``
or ``violated`` verdict with its evidence instead.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SeqpredError", "InputError", "NotCommensurateError", "GuaranteeError", "describe"]


def describe(value: object, limit: int = 80) -> str:
    """Return a short, readable rendering of ``value`` for an error message.

    Arrays are shown by shape and dtype, with their values when small; long strings are cut.
    """
    if isinstance(value, np.ndarray):
        if value.size <= 6:
            text = np.array2string(value, precision=6, separator=", ")
            return f"array({text}, shape={value.shape}, dtype={value.dtype})"
        return f"array(shape={value.shape}, dtype={value.dtype})"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


class SeqpredError(Exception):
    """Base class of every exception raised on purpose by seqpred_verify."""


class InputError(SeqpredError, ValueError):
    """A user-supplied argument violates a documented condition.

    Parameters
    ----------
    argument : str
        Name of the offending argument, as the user wrote it (``"delays"``, ``"h"``).
    value : object
        The value received; rendered with :func:`describe`.
    condition : str
        The condition that was violated, stated positively ("must be > 0").
    fix : str
        What the user should do instead.
    """

    def __init__(self, argument: str, value: object, condition: str, fix: str) -> None:
        self.argument = argument
        self.value = value
        self.condition = condition
        self.fix = fix
        super().__init__(f"{argument}={describe(value)}: {condition}. Fix: {fix}")


class NotCommensurateError(InputError):
    """The delays have no common step ``h <= h_max`` (to the alignment tolerance)."""


class GuaranteeError(InputError):
    """A design was asked for a theorem's guarantee that its parameters do not meet."""
