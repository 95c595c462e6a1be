"""``python -m seqpred_verify.certificates switching EXAMPLE --m M [--period T --duty D]``: the switching search of
:mod:`.switching` on an example's stage block (the command its reports name)."""

from __future__ import annotations

import sys

from .switching import main

if __name__ == "__main__":
    if sys.argv[1:2] != ["switching"]:
        print("usage: python -m seqpred_verify.certificates switching EXAMPLE --m M [--period T --duty D]")
        sys.exit(2)
    sys.exit(main(sys.argv[2:]))
