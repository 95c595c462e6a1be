"""
Why predictors: the same law without them
=========================================

The S1 pendulum law ``alpha(x) = -25 (x_1 + x_2)`` applied straight through the input delay ``d = 2``
(:func:`~seqpred_verify.simulate_no_predictor`) against the same law fed by ``m = 4`` sequential
predictors. Without them the loop blows up; the integrator reports it (status and blow-up time).
"""

# %%
import matplotlib.pyplot as plt

from seqpred_verify import get_example, simulate, simulate_no_predictor

ex = get_example("pendulum-s1")
design = ex.design
bare = simulate_no_predictor(design.system, design.controller, ex.x_history, d=design.d, T=20.0)
with_predictors = simulate(design, ex.x_history, ex.z_history, T=20.0)
print(f"no predictor: status {bare.status}, blow-up at t = {bare.raw.t_blowup[0]:.3g}")
print(f"m = 4 predictors: status {with_predictors.status}, |x(20)| = {with_predictors.state_norm[0, -1]:.3g}")

fig, ax = plt.subplots(figsize=(5, 3.4))
ax.semilogy(bare.t, bare.state_norm[0], label="u(t) = alpha(x(t - d)): no predictor")
ax.semilogy(with_predictors.t, with_predictors.state_norm[0], label="u(t) = alpha(z_4(t))")
ax.set(xlabel="t", ylabel="|x(t)|")
ax.legend(fontsize=8)
fig.tight_layout()
