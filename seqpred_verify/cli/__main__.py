"""``python -m seqpred_verify.cli``: the ``seqpred-verify`` command line."""

import sys

from .main import main

sys.exit(main())
