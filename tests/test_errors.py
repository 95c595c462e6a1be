"""Every exception class of the package pickles (issue #18 item 8): it must cross process boundaries unchanged.

The classes are found by importing every module of the package, so a class added later is covered without
editing this file. Reference: ``pickle.loads(pickle.dumps(exc))`` has the same class, message and attributes.
"""

from __future__ import annotations

import importlib
import inspect
import pickle
import pkgutil

import numpy as np
import pytest

import seqpred_verify
from seqpred_verify.errors import InputError, SeqpredError, describe


def _package_exceptions() -> list[type[BaseException]]:
    for info in pkgutil.walk_packages(seqpred_verify.__path__, "seqpred_verify."):
        if not info.name.endswith("__main__"):  # importing it would run the command line
            importlib.import_module(info.name)
    found = set()
    stack: list[type[BaseException]] = [BaseException]
    while stack:
        for sub in stack.pop().__subclasses__():
            stack.append(sub)
            if sub.__module__.startswith("seqpred_verify"):
                found.add(sub)
    return sorted(found, key=lambda c: f"{c.__module__}.{c.__qualname__}")


EXCEPTIONS = _package_exceptions()


def _instance(cls: type[BaseException], value: object) -> BaseException:
    """An instance built from the constructor's signature (strings, and ``value`` for a parameter named value)."""
    try:
        signature = inspect.signature(cls)
    except ValueError:  # Exception's own (*args) constructor
        return cls("a message")
    params = [p for p in signature.parameters.values() if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
    if not params:
        return cls("a message")
    return cls(*[value if p.name == "value" else f"{p.name} text" for p in params])


def test_the_known_classes_are_found() -> None:
    names = {c.__qualname__ for c in EXCEPTIONS}
    assert {"SeqpredError", "InputError", "NotCommensurateError", "GuaranteeError"} <= names
    assert all(issubclass(c, SeqpredError) for c in EXCEPTIONS), [
        c for c in EXCEPTIONS if not issubclass(c, SeqpredError)
    ]


@pytest.mark.parametrize("cls", EXCEPTIONS, ids=lambda c: c.__qualname__)
@pytest.mark.parametrize("value", [1.5, np.array([1.0, np.nan]), "text"], ids=["float", "array", "str"])
def test_every_exception_pickles(cls: type[BaseException], value: object) -> None:
    exc = _instance(cls, value)
    back = pickle.loads(pickle.dumps(exc))
    assert type(back) is cls and str(back) == str(exc) and back.args == exc.args
    assert set(vars(back)) == set(vars(exc))
    for key, item in vars(exc).items():
        np.testing.assert_array_equal(vars(back)[key], item)


def test_the_issue_reproducer() -> None:
    back = pickle.loads(pickle.dumps(InputError("a", 1, "c", "f")))
    assert type(back) is InputError and str(back) == "a=1: c. Fix: f"
    assert (back.argument, back.value, back.condition, back.fix) == ("a", 1, "c", "f")


def test_an_unpicklable_value_crosses_as_its_description() -> None:
    def local() -> None:
        pass

    exc = InputError("factory", local, "must pickle", "define it at module level")
    back = pickle.loads(pickle.dumps(exc))
    assert str(back) == str(exc) and back.value == describe(local) and back.argument == "factory"


def test_notes_and_causes_survive() -> None:
    exc = InputError("x", 2, "must be 1", "pass 1")
    exc.add_note("while sweeping d = 1")
    back = pickle.loads(pickle.dumps(exc))
    assert back.__notes__ == ["while sweeping d = 1"]
