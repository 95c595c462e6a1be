"""
Verify your own design
======================

From a plant of your own to evidence you can hand on: the plant, the checks of the paper's
assumptions, the sequential-predictor design, a simulation, a property test and the saved results.
Each step says what kind of evidence it gives (:doc:`/theory`): a certificate re-checked in numpy, an
exact computation, or simulation evidence, which supports a claim and never certifies it.

The plant here is a damped oscillator with a delayed spring and a saturating (``tanh``) coupling:

.. math::

    \\dot x_1 = x_2, \\qquad
    \\dot x_2 = -x_1 - 0.5\\, x_2 - 0.3\\, x_1(t - 0.5) + 0.5 \\tanh(x_1) + u(t - d),

with an input delay ``d = 1`` to compensate.
"""

# %%
# 1. The plant
# ------------
# :func:`~seqpred_verify.lure_system` builds ``f`` from the structured (Lur'e) form
# ``A0 x + sum_j A_j x(t - delta_j) + B u + E phi(C0 x + ...)`` and keeps the matrices: the
# certificates need them (a plain :class:`~seqpred_verify.RetardedSystem` with a Python ``f`` gets
# sampled, uncertified bounds only). A ``control.StateSpace`` plus ``E``, ``C0`` and ``phi`` gives
# the same plant through :func:`~seqpred_verify.control.interop.from_statespace`. Names and units of the
# states and inputs label the figures, tables and messages.
import numpy as np

from seqpred_verify import TANH, lure_system

plant = lure_system(
    A0=[[0.0, 1.0], [-1.0, -0.5]],
    B=[[0.0], [1.0]],
    delayed=[(0.5, [[0.0, 0.0], [-0.3, 0.0]])],
    E=[[0.0], [0.5]],
    C0=[[1.0, 0.0]],
    phi=TANH,
    name="delayed oscillator",
    state_names=("position", "velocity"),
    state_units=("m", "m/s"),
    input_names=("force",),
    input_units=("N",),
)
print(plant.n, plant.p, plant.delays, [plant.state_label(i) for i in range(plant.n)])

# %%
# 2. The delay-free controller
# ----------------------------
# Assumption 1 asks for a law ``u = alpha(x)`` that makes the delay-free loop globally exponentially
# stable. Here it is an LQR gain computed by python-control on the plant linearised at the origin
# (:func:`~seqpred_verify.control.interop.to_statespace`; ``pip install 'seqpred-verify[control]'``).
# Any ``K`` works the same way through :func:`~seqpred_verify.linear_controller`.
from seqpred_verify.control.interop import lqr_controller, to_statespace

print(to_statespace(plant).A)
controller = lqr_controller(plant, Q=np.eye(2), R=1.0)
print("K =", controller.K)

# %%
# 3. Check the assumptions
# ------------------------
# :func:`~seqpred_verify.check_assumptions` returns one :class:`~seqpred_verify.Check` per claim: the
# Lipschitz constants (a sampled lower bound with its witness pair, and a certified upper bound by SDP),
# Assumption 1 (a Lyapunov-Krasovskii certificate with an explicit rate, re-checked in numpy) and the ISS
# gain of Assumption 4.
from seqpred_verify import check_assumptions, summarize

checks = check_assumptions(plant, controller=controller)
print(summarize(checks))

# %%
# A certificate is a theorem about the *declared* model (the matrices, the slope bounds of ``tanh``, the
# gain ``K``); each check lists the hypotheses that tie it to your functions, with their status
# (:mod:`seqpred_verify.verify.hypotheses`). A verdict resting on a hypothesis that was only sampled is
# not "holds":
assumption1 = next(c for c in checks if c.id == "assumption1")
for h in assumption1.evidence["hypotheses"]:
    print(f"{h['status']:10s} {h['id']:16s} {h['statement']}")

# %%
# The design needs the Lipschitz constant ``L_f`` of (Lf). Take the certified upper bound (a sampled
# value is only a lower bound, never "the constant"):
lipschitz = next(c for c in checks if c.id == "lipschitz.f")
L_f = lipschitz.evidence["upper"]
print(f"L_f in [{lipschitz.evidence['lower']:.6g}, {L_f:.6g}], certified: {lipschitz.certified}")

# %%
# 4. The design
# -------------
# :func:`~seqpred_verify.state_feedback` sets the predictor gain ``L_f + eps`` and, by default, the
# smallest ``m`` meeting the ``basis`` bound. The paper's bound (m') is refuted (:doc:`/errata`); the
# corrected bound ``m > k (L_f + k) d / eps`` is the one a proof supports, so ask for it.
from seqpred_verify import state_feedback

design = state_feedback(plant, controller, d=1.0, L_f=L_f, eps=0.5, basis="corrected", require="corrected")
print(f"m = {design.m}, spacing d/m = {design.spacing:.4g}, gain = {design.gain:.4g}")
for bound in design.bounds:
    print(f"  {bound.kind:9s} {bound.label}: m > {bound.value:.4g} -> {'met' if bound.met else 'not met'}")

# %%
# Checking the design adds the theorem's condition on ``m`` with the certified constants
# (``bound.stated``, ``bound.corrected``) and whether the gain exceeds ``L_f``:
design_checks = check_assumptions(design)
for c in design_checks:
    if c.id.startswith(("bound", "gain")):
        print(f"{c.verdict:12s} {c.id:16s} {c.message}")

# %%
# Here Assumption 1 holds with a re-checked certificate (a GES delay-free loop, with ``f`` globally
# Lipschitz with the certified ``L_f``) and ``m`` meets the corrected bound: the hypotheses of Theorem 2
# with its corrected condition are met, and that is what the proof of global asymptotic stability
# rests on (the corrected proof and the refuted printed bound: :doc:`/errata`). When a check is
# ``inconclusive`` instead, its message says which hypothesis was not certified; a simulation cannot
# stand in for it.
#
# 5. Simulate
# -----------
# :func:`~seqpred_verify.simulate` integrates a batch of closed loops at once (batch axis first). Here
# four constant plant histories and zero predictor histories, over 20 s, on the numpy reference engine
# (it starts at once; a compiled engine pays a one-off compilation that large batches repay):
import matplotlib.pyplot as plt

from seqpred_verify import ConstantHistory, simulate

x0 = np.array([[1.0, 0.0], [-1.0, 0.5], [2.0, -1.0], [0.2, 1.5]])
res = simulate(design, ConstantHistory(x0), 0.0, T=20.0, engine="numpy")
print(res.status, res.message)
print("final |x|:", res.state_norm[:, -1])

fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.2))
for b in range(x0.shape[0]):
    ax1.semilogy(res.t, res.state_norm[b], label=f"member {b}")
    ax2.semilogy(res.prediction_t, np.linalg.norm(res.prediction_error[b], axis=-1))
ax1.set(xlabel="t", ylabel="|x(t)|", title="plant")
ax2.set(xlabel="t", ylabel="|z_m(t) - x(t + d)|", title="prediction error")
ax1.legend(fontsize=7)
fig.tight_layout()

# %%
# The decay seen here is simulation evidence for these four histories: it supports the claim that the
# loop is GAS, it does not certify it.
#
# 6. A property test
# ------------------
# In your test suite, let Hypothesis draw the initial histories and
# :func:`~seqpred_verify.verify.gas.assert_gas` judge every member (no blow-up, a decaying fitted
# envelope for the plant and every stage error). With the package installed, its pytest plugin sets
# the Hypothesis profile (few examples, derandomised, for CI; ``pytest --seqpred-thorough`` for many).
# This is the whole test file; here it is run by calling the test function once:
from hypothesis import given, settings

from seqpred_verify.verify.gas import assert_gas
from seqpred_verify.verify.strategies import histories, predictor_histories


@settings(max_examples=3, deadline=None, derandomize=True, database=None)
@given(xs=histories(n=2, r=design.window, batch=2, max_amplitude=2.0), zs=predictor_histories(design, batch=2))
def test_my_design_is_gas(xs, zs):
    assert_gas(design, xs, zs, T=20.0, engine="numpy")


test_my_design_is_gas()
print("property held on every drawn batch")

# %%
# 7. Save the evidence and write a report
# ---------------------------------------
# The result goes to a NetCDF file (:doc:`/results`): MATLAB reads it with ``ncread``, Python with
# xarray, and :meth:`~seqpred_verify.ClosedLoopResult.load` reads back every field. The checks go to
# JSON with :func:`~seqpred_verify.checks_to_json`.
from pathlib import Path

from seqpred_verify import ClosedLoopResult, checks_to_json

res.save("my_design.nc")
Path("my_design_checks.json").write_text(checks_to_json(design_checks))
back = ClosedLoopResult.load("my_design.nc")
print(np.array_equal(back.x, res.x), back.m, back.message == res.message)
print(res.to_pandas().loc[0, ["x_1", "x_2", "u_1"]].tail(3))

# %%
# A stability report puts the checks, the simulations from your initial data and from random
# histories, and the figures into one folder (``report.md``, a self-contained ``report.html``, the PNG
# figures, ``data.json``). An :class:`~seqpred_verify.control.examples.Example` carries the design with
# its initial data and the words the report uses; here a short horizon and no search over ``m``:
from seqpred_verify.control.examples import Example
from seqpred_verify.report import build_report

case = Example(
    design,
    x_history=ConstantHistory([1.0, 0.0]),
    T=20.0,
    description="A damped oscillator with a delayed spring and a tanh coupling, input delay 1 s.",
    reference="tutorial",
)
report, files = build_report(case, "my_report", T=20.0, m_search=False, n_random=2)
print("the simulation from your data converged:", report.ok)
print("\n".join(Path(files["markdown"]).read_text().splitlines()[:12]))

# %%
# From the command line the same design goes through every command when a function returns it
# (``def factory(): return case`` in ``mydesign.py``): ``seqpred-verify check mydesign.py:factory``,
# ``seqpred-verify report mydesign.py:factory --out my_report``, ``seqpred-verify simulate ...``. The
# exit code of ``check`` is 0 (every check holds), 1 (one is violated), 2 (bad input) or 3 (only
# inconclusive verdicts besides those that hold), for CI.
