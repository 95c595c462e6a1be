"""Analysis of simulated closed loops: exponential envelopes, stage errors and the proofs' inequalities."""

from .envelope import EnvelopeFit, fit_envelope

__all__ = ["EnvelopeFit", "fit_envelope"]
