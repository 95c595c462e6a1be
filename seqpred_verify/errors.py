"""Errors raised by seqpred_verify.

Every error a user can trigger with bad input is an :class:`InputError`. Its message names the
argument, quotes the value, states the violated condition and says how to fix it, in the style
of diffrax::

    InputError: delays=(1.0, -0.5): every delay must be finite and > 0. Fix: pass positive delays
    (a term without delay belongs to the undelayed argument).

Verdict-producing code never raises on a failed numerical check: it returns an ``inconclusive``
or ``violated`` verdict with its evidence instead.

Every exception here pickles, so that it crosses process boundaries unchanged (a process-pool sweep
re-raises a worker's :class:`InputError` in the caller as that :class:`InputError`): it travels as its
class, its message and its attributes. An attribute that does not pickle (``value`` may be a lambda or a
local class) travels as its :func:`describe` text.
"""

from __future__ import annotations

import pickle
from typing import Any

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


def _picklable(value: object) -> object:
    """``value`` if it pickles, else its :func:`describe` text."""
    try:
        pickle.dumps(value)
    except Exception:  # noqa: BLE001  (any failure of pickling: PicklingError, TypeError, AttributeError, ...)
        return describe(value)
    return value


def _rebuild(cls: type[SeqpredError], args: tuple[Any, ...], state: dict[str, Any]) -> SeqpredError:
    """Unpickle an exception of ``cls`` without calling its ``__init__`` (whose signature may differ)."""
    exc = cls.__new__(cls)
    Exception.__init__(exc, *args)
    exc.__dict__.update(state)
    return exc


class SeqpredError(Exception):
    """Base class of every exception raised on purpose by seqpred_verify.

    Subclasses pickle whatever their ``__init__`` signature: the message (``args``) and the attributes are
    restored without calling ``__init__`` again.
    """

    def __reduce__(self) -> tuple[Any, ...]:
        state = {key: _picklable(value) for key, value in self.__dict__.items()}
        return (_rebuild, (type(self), tuple(_picklable(a) for a in self.args), state))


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
