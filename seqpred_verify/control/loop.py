"""The closed loop as a schedule of blocks and delays, shared by every engine (numpy and compiled).

State feedback, (u)+(sq'): blocks ``[x, z_1, ..., z_m]``; output feedback, (uo)+(sqo'): blocks
``[x, zhat_0, ..., zhat_m]``. Block ``b`` reads the input ``u(t - u_delays[b])`` (``u = alpha`` of the last
block; the last block's own delay is 0), its state delays ``delta_j``, and, from block ``coupled`` on, the
coupling ``- gain (X_b(t - spacing) - X_{b-1}(t))``. The observer block (output feedback) reads
``y(t) = h(x(t - plant_tau))``. :func:`loop_plan` validates the simulation arguments once, chooses the step
and the save stride, and checks the sizes before any engine allocates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .._validate import positive
from ..errors import InputError
from ..integrate.grid import auto_step
from ..integrate.problem import check_sizes, check_step
from .design import OutputFeedbackDesign, StateFeedbackDesign
from .result import save_stride

__all__ = ["LoopPlan", "loop_plan", "MAX_PREDICTORS"]

#: Largest number of predictors a closed loop may be simulated with.
MAX_PREDICTORS = 10**4


@dataclass(frozen=True)
class LoopPlan:
    """The block schedule, step and save grid of one simulation (see the module docstring).

    Attributes
    ----------
    kind : {"state", "output"}
    n, m : int
        State dimension and number of predictors.
    blocks : int
        ``m + 1`` (state) or ``m + 2`` (output).
    u_delays : tuple of float
        Per block, the delay of its input read (the plant's is ``plant_d``; the last block's is 0).
    coupled : int
        The first block with the predictor coupling.
    observer : int
        The observer block (1 for output feedback, -1 for none).
    d, tau, spacing, gain : float
        The design's delays, prediction spacing and coupling gain.
    plant_d, plant_tau : float
        The plant's actual input and output delays.
    state_delays : tuple of float
    h : float
        The step.
    save_every, nsteps : int
    """

    kind: str
    n: int
    m: int
    blocks: int
    u_delays: tuple[float, ...]
    coupled: int
    observer: int
    d: float
    tau: float
    spacing: float
    gain: float
    plant_d: float
    plant_tau: float
    state_delays: tuple[float, ...]
    h: float
    save_every: int
    nsteps: int

    @property
    def N(self) -> int:
        """Components of the closed-loop state."""
        return self.blocks * self.n

    @property
    def spans(self) -> list[float]:
        """The delays the save grid steps in whole strides (prediction spacing, input and output delays)."""
        return [self.spacing, self.d, self.plant_d] + ([self.tau, self.plant_tau] if self.kind == "output" else [])

    @property
    def delays(self) -> list[float]:
        """Every delay the closed loop reads (input schedule, spacing, output delay, state delays)."""
        out = [dl for dl in self.u_delays if dl > 0] + ([self.spacing] if self.m else [])
        return out + ([self.plant_tau] if self.kind == "output" else []) + list(self.state_delays)


def loop_plan(
    design: StateFeedbackDesign | OutputFeedbackDesign,
    *,
    T: float,
    h: float | None,
    h_max: float,
    save_dt: float,
    batch: int,
    save_derivative: bool = False,
    plant_d: float | None = None,
    plant_tau: float | None = None,
    m: int | None = None,
    d: float | None = None,
) -> LoopPlan:
    """Validate a simulation's arguments and lay out its closed loop (``m``, ``d`` override the design's: baseline)."""
    T, save_dt = positive("T", T), positive("save_dt", save_dt)
    system = design.system
    m = design.m if m is None else m
    d = design.d if d is None else d
    if m > MAX_PREDICTORS:
        raise InputError(
            "m", m, f"must be at most {MAX_PREDICTORS} to be simulated", "use fewer predictors (or a shorter delay)"
        )
    pd = d if plant_d is None else positive("plant_d", plant_d)
    if isinstance(design, OutputFeedbackDesign):
        tau, H = design.tau, design.spacing
        ptau = tau if plant_tau is None else positive("plant_tau", plant_tau)
        u_delays = (pd, d + tau) + tuple(d + tau - i * H for i in range(1, m)) + (0.0,)
        base = dict(kind="output", blocks=m + 2, coupled=2, observer=1, tau=tau, spacing=H, plant_tau=ptau)
    else:
        hp = d / m if m else d
        u_delays = (pd,) + tuple(d - i * hp for i in range(1, m)) + ((0.0,) if m else ())
        base = dict(kind="state", blocks=m + 1, coupled=1, observer=-1, tau=0.0, spacing=hp, plant_tau=0.0)
    draft = LoopPlan(
        n=system.n, m=m, u_delays=u_delays, d=d, gain=design.gain if m else 0.0, plant_d=pd,
        state_delays=tuple(system.delays), h=1.0, save_every=1, nsteps=0, **base,  # type: ignore[arg-type]
    )  # fmt: skip
    step = auto_step(draft.spans, draft.delays, h_max) if h is None else check_step(h, draft.delays, T)
    check_step(step, draft.delays, T)
    every = save_stride(step, save_dt, draft.spans)
    nsteps = int(math.ceil(T / (step * every) - 1e-9)) * every
    back = max(draft.delays, default=0.0) / step
    check_sizes(batch, draft.N, nsteps, every, int(2 * back) + 5, save_derivative)
    return LoopPlan(**{**draft.__dict__, "h": step, "save_every": every, "nsteps": nsteps})
