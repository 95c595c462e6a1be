"""
Pendulum, output feedback (Section VI, Figs. 5-6)
=================================================

The pendulum with ``y = x_1(t - tau)``, ``d = tau = 1``, ``delta = 2``, ``m = 20`` predictors
``zhat_0..zhat_20`` (sqo') and the Luenberger observer ``L = [1, 1.5]^T`` with the sign that makes the
error dynamics ``(A - L C) e`` (the paper prints the opposite sign, under which the observer diverges:
:doc:`/errata`, entry pob-sign).
"""

# %%
import matplotlib.pyplot as plt

from seqpred_verify import get_example, simulate

ex = get_example("pendulum-o1")
design = ex.design
print(
    f"m = {design.m}, H = (d + tau)/m = {design.spacing:g}, gain K = {design.gain:g}, L = {design.observer.L.ravel()}"
)
for note in ex.notes:
    print("note:", note)

# %%
# 30 s of the transient (the paper's Figs. 5-6); the loop is still oscillating there and settles by
# about 60 s (the report of this case runs it that long).
res = simulate(design, ex.x_history, ex.z_history, T=30.0, engine="numpy")
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.4))
ax1.plot(res.t, res.x[0, :, 0], label="x_1")
ax1.plot(res.t, res.x[0, :, 1], label="x_2")
ax1.plot(res.t, res.y[0, :, 0], ":", label="y = x_1(t - tau)")
ax1.set(xlabel="t", title="transient (Fig. 5)")
ax1.legend(fontsize=8)
for j in range(2):
    ax2.plot(res.prediction_t, res.x_ahead[0, :, j], f"C{j}", label=f"x_{j + 1}(t + d)")
    ax2.plot(res.prediction_t, res.prediction[0, :, j], f"C{j}--", label=f"zhat_m,{j + 1}(t)")
ax2.set(xlabel="t", title="prediction (Fig. 6)")
ax2.legend(fontsize=8, ncol=2)
fig.tight_layout()
print(f"status {res.status}, |x(30)| = {res.state_norm[0, -1]:.3g}, max |x| = {res.state_norm[0].max():.3g}")
