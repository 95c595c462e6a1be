"""Test configuration: load the seqpred_verify pytest plugin (Hypothesis profiles, fixtures).

Once the ``pytest11`` entry point ``seqpred_verify`` is installed the plugin loads by itself; this line
keeps the suites working from a plain checkout (``-p seqpred_verify.verify.pytest_plugin`` semantics).
"""

import importlib.metadata

_registered = any(
    ep.value == "seqpred_verify.verify.pytest_plugin" for ep in importlib.metadata.entry_points(group="pytest11")
)
pytest_plugins = [] if _registered else ["seqpred_verify.verify.pytest_plugin"]
