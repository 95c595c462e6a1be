"""
Why predictors: the same law without them
=========================================

The S1 pendulum law ``alpha(x) = -25 (x_1 + x_2)`` applied straight through the input delay ``d = 2``
(:func:`~seqpred_verify.simulate_no_predictor`) against the same law fed by ``m = 4`` sequential
predictors. Without them the origin is unstable -- the loop linearised at the origin,
``x' = (A_0 + E C_0) x + A_1 x(t - 1) + B K x(t - 2)`` (``sin`` has slope 1 at 0), has a characteristic
root with positive real part (:func:`~seqpred_verify.certificates.spectral_abscissa`) -- and the
simulated loop blows up; the integrator reports it (``success`` is False) and when (``raw.t_blowup``).
"""

# %%
import matplotlib.pyplot as plt

from seqpred_verify import get_example, simulate, simulate_no_predictor
from seqpred_verify.certificates import spectral_abscissa

ex = get_example("pendulum-s1")
design = ex.design
s = design.system.structure
K = design.controller.K
linearised = spectral_abscissa(s.A[0] + s.E @ s.C[0], [(1.0, s.A[1]), (design.d, s.B @ K)])
print(f"no predictor, linearised at the origin: spectral abscissa {linearised.abscissa:+.4f}")

bare = simulate_no_predictor(design.system, design.controller, ex.x_history, d=design.d, T=30.0)
with_predictors = simulate(design, ex.x_history, ex.z_history, T=30.0, engine="numpy")
print(f"no predictor: success {bare.success}, blow-up at t = {bare.raw.t_blowup[0]:.3g}")
print(f"m = 4 predictors: success {with_predictors.success}, |x(30)| = {with_predictors.state_norm[0, -1]:.3g}")

fig, ax = plt.subplots(figsize=(5, 3.4))
ax.semilogy(bare.t, bare.state_norm[0], label="u(t) = alpha(x(t)): no predictor")
ax.semilogy(with_predictors.t, with_predictors.state_norm[0], label="u(t) = alpha(z_4(t))")
ax.set(xlabel="t", ylabel="|x(t)|")
ax.legend(fontsize=8)
fig.tight_layout()
