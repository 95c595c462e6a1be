"""Verification: the assumption checks (:mod:`.checks`), GAS evidence from simulations (:mod:`.gas`), Hypothesis
strategies (:mod:`.strategies`), the pytest plugin (:mod:`.pytest_plugin`), sweeps of the empirical minimal m
(:mod:`.sweep`) and the counterexample search against the paper's bounds (:mod:`.counterexamples`)."""
