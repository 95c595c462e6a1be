"""
The bound (m') is false: a counterexample (erratum m-prime)
===========================================================

Theorem 2 / Corollary 1 claim that ``m > (L_f + eps)^2 d`` makes the closed loop GAS. A rotation
``f = J x + B u`` with ``J = [[0, 1], [-1, 0]]`` (``L_f = 1``), ``alpha = -2 x_2``, ``eps = 0.1``,
``d = 1.6`` and ``m = 2 > 1.936`` has unstable predictor errors: the first stage error
``e_1 = z_1(t) - x(t + d/m)`` obeys ``e_1' = J e_1 - 1.1 e_1(t - 0.8)``, which has a characteristic root with
positive real part. Two independent methods agree: the spectral abscissa of that linear DDE
(:func:`~seqpred_verify.certificates.spectral_abscissa`) and the growth of ``e_1`` in the simulated loop
(:func:`~seqpred_verify.analysis.stage_errors`).
"""

# %%
import matplotlib.pyplot as plt
import numpy as np

from seqpred_verify import ConstantHistory, linear_controller, lure_system, simulate, state_feedback
from seqpred_verify.analysis import stage_errors
from seqpred_verify.certificates import spectral_abscissa

J = np.array([[0.0, 1.0], [-1.0, 0.0]])
plant = lure_system(J, [[0.0], [1.0]], name="rotation")
design = state_feedback(plant, linear_controller([[0.0, -2.0]]), d=1.6, L_f=1.0, eps=0.1, m=2)
stated = next(b for b in design.bounds if b.kind == "stated")
print(f"stated bound {stated.label}: m > {stated.value:.4g}, met: {stated.met}")

# %%
# The stage-error dynamics of (sq'): ``e_1' = J e_1 - k e_1(t - d/m)`` with ``k = L_f + eps = 1.1``.
spec = spectral_abscissa(J, [(design.spacing, -design.gain * np.eye(2))])
print(f"spectral abscissa of the error dynamics: {spec.abscissa:+.4f}")

# %%
# In the simulated loop ``|e_1|`` grows at that rate. The second stage is driven by the first through
# the same dynamics (a double root of the cascade), and so is the plant: their norms grow like
# ``t exp(0.0654 t)``, whose log-slope ``0.0654 + 1/t`` approaches the abscissa from above.
res = simulate(design, ConstantHistory([1.0, 0.0]), 0.0, T=40.0, save_derivative=True, engine="numpy")
se = stage_errors(res)
fig, ax = plt.subplots(figsize=(5.5, 3.6))
window = (se.t >= 10.0) & (se.t <= 38.0)
for i in se.stages:
    norm = se.norm(i)[0]
    rate = np.polyfit(se.t[window], np.log(norm[window]), 1)[0]
    print(f"fitted growth of |e_{i}| on [10, 38]: {rate:+.4f}")
    ax.semilogy(se.t, norm, label=f"|e_{i}(t)|, fitted rate {rate:+.3f} on [10, 38]")
ax.semilogy(res.t, res.state_norm[0], "k", lw=0.8, label="|x(t)|")
ax.semilogy(se.t, np.exp(spec.abscissa * se.t), "k:", label=f"exp({spec.abscissa:.4f} t)")
ax.set(xlabel="t", title="m = 2 meets (m') and the loop diverges")
ax.legend(fontsize=7)
fig.tight_layout()
