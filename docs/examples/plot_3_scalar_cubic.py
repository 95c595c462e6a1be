"""
A non-affine scalar system (Section V, Example)
===============================================

``x' = sin(x^5) / (1 + x^4) + u^3(t - d)`` with ``alpha(x) = -x`` (Theorem 5), ``d = 0.25``, ``m = 10``.
The delay-free loop ``x' = sin(x^5)/(1 + x^4) - x^3`` is globally asymptotically stable but not
exponentially: near the origin ``x' ~ -x^3``, so ``|x(t)|`` decays like ``t^(-1/2)``, not like an
exponential. A fitted exponential envelope would mislead here; the check of Assumption 1 says
``inconclusive`` for such a loop rather than "holds".
"""

# %%
import matplotlib.pyplot as plt
import numpy as np

from seqpred_verify import get_example, simulate

ex = get_example("scalar-cubic")
res = simulate(ex.design, ex.x_history, ex.z_history, T=20.0, engine="numpy")
t, x = res.t, np.abs(res.x[0, :, 0])

# %%
# On log-log axes the tail bends towards a line of slope ``-1/2``: ``x' = -x^3`` gives
# ``x(t) = x_0 / sqrt(1 + 2 x_0^2 t)``. Over a finite window the slope is steeper than ``-1/2`` and the
# same for the simulated loop and for that reference curve, started at the simulated ``x(5)``.
fig, ax = plt.subplots(figsize=(5, 3.4))
ax.loglog(t[1:], x[1:], label="|x(t)|, closed loop with predictors")
x5 = x[np.searchsorted(t, 5.0)]
tail = t[t >= 5.0]
reference = x5 / np.sqrt(1 + 2 * x5**2 * (tail - 5.0))
ax.loglog(tail, reference, "k--", label="x' = -x^3 from t = 5")
ax.set(xlabel="t", ylabel="|x|")
ax.legend(fontsize=8)
fig.tight_layout()
late, late_ref = t >= 10.0, tail >= 10.0
slope = np.polyfit(np.log(t[late]), np.log(x[late]), 1)[0]
slope_ref = np.polyfit(np.log(tail[late_ref]), np.log(reference[late_ref]), 1)[0]
print(f"log-log slope over t in [10, 20]: simulated {slope:.3f}, reference x' = -x^3 {slope_ref:.3f}")
