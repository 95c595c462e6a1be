"""Designs and closed loops: the paper's bounds on m (:mod:`.theorems`), state- and output-feedback designs
(:mod:`.design`), the closed loops (sq')/(sqo') on the numpy path (:mod:`.closedloop`) and the compiled path
(:mod:`.fast`), their common result (:mod:`.result`), the dispatcher :func:`~.simulate.simulate`, and the
built-in examples (:mod:`.examples`)."""
