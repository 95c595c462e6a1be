"""pytest plugin of seqpred_verify: Hypothesis settings profiles, a ``--seqpred-thorough`` option, fixtures.

Profiles (registered on import):

* ``"seqpred-fast"`` (the default under this plugin, for CI): few examples per property
  (:data:`FAST_EXAMPLES`), no deadline (a closed-loop simulation takes about a second), derandomised
  so that CI runs are reproducible, no example database, no "explain" phase (it re-runs the failing example
  many times to annotate it), and **bounded shrinking**: a failure is shrunk for
  at most :data:`FAST_SHRINK_SECONDS` seconds and :data:`FAST_SHRINKS` successful shrinks (Hypothesis's
  defaults are 300 s and 500, which for properties that each run a simulation meant a failing test took
  over five minutes to report). The bounds are Hypothesis's module constants
  ``hypothesis.internal.conjecture.engine.MAX_SHRINKING_SECONDS`` / ``MAX_SHRINKS``, which it documents as
  monkeypatchable; they are set while the fast profile is active and restored at the end of the session.
  When the time bound stops shrinking, Hypothesis prints its own warning ("... more than five minutes ...",
  its fixed wording) and reports the failure shrunk so far.
* ``"seqpred-thorough"``: :data:`THOROUGH_EXAMPLES` examples per property, random seeds, the example
  database on (failures are replayed), a generous deadline.

Select one with ``pytest --seqpred-thorough`` or Hypothesis's own ``pytest --hypothesis-profile
seqpred-thorough``; an explicit ``--hypothesis-profile`` is always respected. The plugin is enabled by
the ``pytest11`` entry point ``seqpred_verify`` or ``pytest -p seqpred_verify.verify.pytest_plugin`` (or
``pytest_plugins = ["seqpred_verify.verify.pytest_plugin"]`` in a conftest).

Settings a test fixes itself with ``@settings(...)`` override the profile for that test only.

Fixtures: ``seqpred_profile`` (the active profile name), ``seqpred_thorough`` (bool) and
``seqpred_example`` (a cached :func:`~seqpred_verify.control.examples.load_example`: a built-in name or
``module:factory``).
"""

from __future__ import annotations

from collections.abc import Callable
from datetime import timedelta
from functools import cache

import pytest
from hypothesis import HealthCheck, Phase, settings
from hypothesis.internal.conjecture import engine as _engine

from ..control.examples import Example, load_example

__all__ = [
    "FAST",
    "THOROUGH",
    "FAST_EXAMPLES",
    "FAST_SHRINK_SECONDS",
    "FAST_SHRINKS",
    "THOROUGH_EXAMPLES",
    "active_profile",
    "pytest_addoption",
    "pytest_configure",
    "pytest_unconfigure",
    "seqpred_example",
    "seqpred_profile",
    "seqpred_thorough",
]

FAST, THOROUGH = "seqpred-fast", "seqpred-thorough"
FAST_EXAMPLES = 5
"""Examples per property in the fast profile (each draws a batch of histories: one simulation)."""
FAST_SHRINK_SECONDS = 15
"""Most seconds the fast profile spends shrinking one failure (Hypothesis's default: 300)."""
FAST_SHRINKS = 100
"""Most successful shrinks of one failure in the fast profile (Hypothesis's default: 500)."""
THOROUGH_EXAMPLES = 60
"""Examples per property in the thorough profile."""

settings.register_profile(
    FAST,
    max_examples=FAST_EXAMPLES,
    deadline=None,
    derandomize=True,
    database=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    phases=(Phase.explicit, Phase.reuse, Phase.generate, Phase.target, Phase.shrink),  # no explain: more runs
)
settings.register_profile(
    THOROUGH,
    max_examples=THOROUGH_EXAMPLES,
    deadline=timedelta(seconds=60),
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)

_active: list[str] = [FAST]
_HYPOTHESIS_BOUNDS = {"MAX_SHRINKING_SECONDS": _engine.MAX_SHRINKING_SECONDS, "MAX_SHRINKS": _engine.MAX_SHRINKS}


def _bound_shrinking(fast: bool) -> None:
    """Set Hypothesis's shrink bounds for the fast profile, or restore its own."""
    values = {"MAX_SHRINKING_SECONDS": FAST_SHRINK_SECONDS, "MAX_SHRINKS": FAST_SHRINKS} if fast else _HYPOTHESIS_BOUNDS
    for name, value in values.items():
        setattr(_engine, name, value)


def active_profile() -> str:
    """Name of the profile this plugin loaded (or the one given with ``--hypothesis-profile``)."""
    return _active[0]


def pytest_addoption(parser: pytest.Parser) -> None:
    """Add ``--seqpred-thorough``."""
    group = parser.getgroup("seqpred_verify")
    group.addoption(
        "--seqpred-thorough",
        action="store_true",
        default=False,
        help=f"run the property suites with the Hypothesis profile {THOROUGH!r} "
        f"({THOROUGH_EXAMPLES} examples each) instead of {FAST!r} ({FAST_EXAMPLES})",
    )


def pytest_configure(config: pytest.Config) -> None:
    """Load the thorough profile on ``--seqpred-thorough``, else the fast one unless a profile was given."""
    chosen = config.getoption("hypothesis_profile", default=None)
    if config.getoption("--seqpred-thorough", default=False):
        chosen = THOROUGH
    elif chosen is None:
        chosen = FAST
    settings.load_profile(chosen)
    _active[0] = chosen
    _bound_shrinking(chosen == FAST)


def pytest_unconfigure(config: pytest.Config) -> None:
    """Restore Hypothesis's own shrink bounds."""
    _bound_shrinking(False)


@pytest.fixture(scope="session")
def seqpred_profile() -> str:
    """The active Hypothesis profile name."""
    return active_profile()


@pytest.fixture(scope="session")
def seqpred_thorough(seqpred_profile: str) -> bool:
    """True under the thorough profile."""
    return seqpred_profile == THOROUGH


@cache
def _example(spec: str) -> Example:
    return load_example(spec)


@pytest.fixture(scope="session")
def seqpred_example() -> Callable[[str], Example]:
    """A cached :func:`~seqpred_verify.control.examples.load_example` (a built-in name or ``module:factory``;
    cases are immutable, so sharing them is safe)."""
    return _example
