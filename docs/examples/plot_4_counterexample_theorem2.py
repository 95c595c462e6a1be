"""
The bound (m') is false: a counterexample (erratum m-prime)
===========================================================

Theorem 2 / Corollary 1 claim that ``m > (L_f + eps)^2 d`` makes the closed loop GAS. A rotation
``f = J x + B u`` with ``J = [[0, 1], [-1, 0]]`` (``L_f = 1``), ``alpha = -2 x_2``, ``eps = 0.1``,
``d = 1.6`` and ``m = 2 > 1.936`` has unstable predictor errors: the error ``e_1' = J e_1 - 1.1 e_1(t - 0.8)``
has a root with positive real part. Two independent methods agree: the exact spectral abscissa of the
linear DDE (:func:`~seqpred_verify.certificates.spectral_abscissa`) and the growth of the simulated loop.
"""

# %%
import matplotlib.pyplot as plt
import numpy as np

from seqpred_verify import ConstantHistory, linear_controller, lure_system, simulate, state_feedback
from seqpred_verify.certificates import spectral_abscissa

J = np.array([[0.0, 1.0], [-1.0, 0.0]])
plant = lure_system(J, [[0.0], [1.0]], name="rotation")
design = state_feedback(plant, linear_controller([[0.0, -2.0]]), d=1.6, L_f=1.0, eps=0.1, m=2)
stated = next(b for b in design.bounds if b.kind == "stated")
print(f"stated bound {stated.label}: m > {stated.value:.4g}, met: {stated.met}")

# %%
# The predictor-error dynamics of (sq'): ``e_1' = J e_1 - k e_1(t - d/m)`` with ``k = 1.1``.
spec = spectral_abscissa(J, [(design.spacing, -design.gain * np.eye(2))])
print(f"spectral abscissa of the error dynamics: {spec.abscissa:+.4f} (growth rate)")

# %%
# The simulated loop grows at the same rate:
res = simulate(design, ConstantHistory([1.0, 0.0]), 0.0, T=40.0)
t, norm = res.t, res.state_norm[0]
late = t >= 20.0
rate = np.polyfit(t[late], np.log(norm[late]), 1)[0]
print(f"fitted growth of |x(t)| on [20, 40]: {rate:+.4f}")
fig, ax = plt.subplots(figsize=(5, 3.4))
ax.semilogy(t, norm, label="|x(t)|")
ax.semilogy(
    t[late],
    np.exp(np.polyval(np.polyfit(t[late], np.log(norm[late]), 1), t[late])),
    "k--",
    label=f"fit, rate {rate:+.3f}",
)
ax.set(xlabel="t", title="m = 2 meets (m') and the loop diverges")
ax.legend(fontsize=8)
fig.tight_layout()
