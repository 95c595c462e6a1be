"""The ``seqpred-verify`` command line (:func:`main`; ``python -m seqpred_verify.cli``)."""

from .main import main

__all__ = ["main"]
