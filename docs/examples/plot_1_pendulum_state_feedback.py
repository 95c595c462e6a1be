"""
Pendulum, state feedback (Section VI, Figs. 1-4)
================================================

The inverted pendulum (pen) with a delayed damping term, ``J theta'' + zeta theta'(t - delta) - M g l sin theta
= u(t - d)``, under ``alpha(x) = -25 (x_1 + x_2)`` and the sequential predictors (sq'): S1 (``d = 2``,
``delta = 1``, ``m = 4``) and S2 (``d = 4``, ``delta = 2``, ``m = 8``), predictor gain 1.3, from the paper's
initial data ``x(s) = (1, 0)`` and ``z_i(s) = (0.2, 0.1)``.
"""

# %%
# The designs record the bound on ``m`` as printed, (m'), and as a correct proof supports: S1 meets
# the printed one (``4 > 3.38``) and not the corrected one, so no theorem covers it (:doc:`/errata`).
import matplotlib.pyplot as plt
import numpy as np

from seqpred_verify import get_example, simulate

for name in ("pendulum-s1", "pendulum-s2"):
    for b in get_example(name).design.bounds:
        print(f"{name}: {b.kind:9s} {b.label} m > {b.value:.4g}: {'met' if b.met else 'not met'} (m = {b.m})")

# %%
# Transients (Figs. 1 and 3) and the prediction ``z_m(t)`` against the state it predicts, ``x(t + d)``
# (Figs. 2 and 4):
fig, axes = plt.subplots(2, 2, figsize=(9, 5.5), sharex="col")
for col, (name, T) in enumerate((("pendulum-s1", 20.0), ("pendulum-s2", 30.0))):
    ex = get_example(name)
    res = simulate(ex.design, ex.x_history, ex.z_history, T=T, engine="numpy")
    axes[0, col].plot(res.t, res.x[0, :, 0], label="x_1 = theta")
    axes[0, col].plot(res.t, res.x[0, :, 1], label="x_2 = theta'")
    axes[0, col].set_title(f"{name}: d = {ex.design.d:g}, m = {ex.design.m}")
    for j in range(2):
        axes[1, col].plot(res.prediction_t, res.x_ahead[0, :, j], f"C{j}", label=f"x_{j + 1}(t + d)")
        axes[1, col].plot(res.prediction_t, res.prediction[0, :, j], f"C{j}--", label=f"z_m,{j + 1}(t)")
    axes[1, col].set_xlabel("t")
    print(f"{name}: status {res.status}, |x(T = {T:g})| = {res.state_norm[0, -1]:.3g}")
axes[0, 0].legend(fontsize=8)
axes[1, 0].legend(fontsize=8, ncol=2)
fig.tight_layout()

# %%
# The prediction error ``z_m(t) - x(t + d)`` decays once the predictors have caught up:
ex = get_example("pendulum-s1")
res = simulate(ex.design, ex.x_history, ex.z_history, T=20.0, engine="numpy")
err = np.linalg.norm(res.prediction_error[0], axis=-1)
fig, ax = plt.subplots(figsize=(5, 3))
ax.semilogy(res.prediction_t, err)
ax.set(xlabel="t", ylabel="|z_m(t) - x(t + d)|", title="S1 prediction error")
fig.tight_layout()
