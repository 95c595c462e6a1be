"""Executable proof obligations for Yu & Lin, "Compensation of Input/Output Delays for Retarded Systems by
Sequential Predictors: a Lyapunov-Halanay Method".

Every displayed step of the proofs (keyed by its equation label), the conditions on m, the lemmas, the
corollaries, Remark 2, Section V's Example and Section VI's numbers is an :class:`~proofs._obligation.Obligation`
whose check returns "verified", "refuted" (with a counterexample and the corrected statement) or "not
mechanically checkable" (with the reason). ``python -m proofs.run`` runs them all and writes
``proofs/REPORT.md``; ``proofs/ERRATA.md`` lists the errata with the command that shows each.
"""

from ._obligation import Finding, Obligation, ObligationResult, run_obligation

__all__ = ["Finding", "Obligation", "ObligationResult", "run_obligation"]
