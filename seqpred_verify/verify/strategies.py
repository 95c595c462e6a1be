"""Hypothesis strategies for initial histories, Lipschitz linear fields, structured systems and designs.

The factories follow ``hypothesis.extra.numpy``: keyword-only arguments, validated when the strategy is
*built* (a bad argument raises :class:`~seqpred_verify.errors.InputError` naming it, before any example
is drawn), arrays batch-axis-first.

* :func:`histories` draws a batch of continuous initial histories ``phi in C([-r, 0], R^n)`` (Section II
  of the paper), each member independently of one of the kinds ``"constant"``, ``"piecewise_linear"``,
  ``"fourier"``. Examples shrink toward simple histories: the kinds are tried in the order given
  (constants first), coefficients toward 0 and the guaranteed component (``min_amplitude``) toward
  ``+min_amplitude``.
* :func:`predictor_histories` draws independent, nonzero histories for every predictor ``z_1..z_m`` of
  (sq') (and the observer ``zhat_0`` of (sqo')), in the layout :func:`seqpred_verify.simulate` accepts.
* :func:`lipschitz_linear_systems` draws linear retarded fields ``x' = A_0 x + sum_j A_j x(t - delta_j)``
  whose Lipschitz constant in the norm of (Lf) (the max of the block norms) is at most ``L`` (and equal
  to it to ~1e-9 where the exact value is certified: always for ``k <= 1``), with a real or complex
  spectrum of ``A_0``.
* :func:`structured_systems` and :func:`designs` draw Lur'e systems (:func:`seqpred_verify.lure_system`)
  and state- or output-feedback designs for them with a valid (over-estimated) Lipschitz constant.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

import numpy as np
from hypothesis import strategies as st

from .._validate import positive
from ..control.design import (
    Controller,
    OutputFeedbackDesign,
    StateFeedbackDesign,
    linear_controller,
    luenberger,
    output_feedback,
    state_feedback,
)
from ..errors import InputError
from ..model.history import (
    ConstantHistory,
    FourierHistory,
    History,
    PiecewiseLinearHistory,
    concat_histories,
    stack_histories,
)
from ..model.system import SAT, SIN, TANH, Nonlinearity, RetardedSystem, lure_system
from .linear_fields import LinearField, scaled_linear_field

__all__ = [
    "HISTORY_KINDS",
    "design_window",
    "designs",
    "histories",
    "lipschitz_linear_systems",
    "predictor_histories",
    "structured_systems",
]

HISTORY_KINDS = ("constant", "piecewise_linear", "fourier")
DELAY_GRID = 0.01
"""Delays, input/output delays and predictor spacings are drawn as multiples of this, so that the
default step ``h_max = 0.01`` of :func:`seqpred_verify.simulate` aligns every delay."""
_NONLINEARITIES = (SIN, TANH, SAT)
_MAX_SIZE = 1000  # largest dimension, batch, knot or harmonic count a strategy draws


def _nonneg_float(name: str, value: object) -> float:
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float, np.integer, np.floating))
        or not math.isfinite(float(value))
        or float(value) < 0
    ):
        raise InputError(name, value, "must be a finite real number >= 0", f"pass a non-negative {name}")
    return float(value)


def _int_arg(name: str, value: object, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not minimum <= int(value) <= _MAX_SIZE:
        raise InputError(
            name, value, f"must be an integer in [{minimum}, {_MAX_SIZE}]", f"pass an integer {name} >= {minimum}"
        )
    return int(value)


def _int_choices(name: str, value: object, minimum: int) -> tuple[int, ...]:
    """An int or a non-empty sequence of ints, each >= minimum, as a sorted tuple (simplest first)."""
    items = (value,) if isinstance(value, (int, np.integer)) and not isinstance(value, bool) else value
    if isinstance(items, (str, bytes)) or not isinstance(items, Sequence) or not items:
        raise InputError(
            name,
            value,
            "must be an integer or a non-empty sequence of integers",
            f"pass e.g. {name}={minimum} or {name}=({minimum}, {minimum + 1})",
        )
    return tuple(sorted({_int_arg(name, v, minimum) for v in items}))


def _kinds(value: object) -> tuple[str, ...]:
    items = (value,) if isinstance(value, str) else value
    if not isinstance(items, Sequence) or not items or any(k not in HISTORY_KINDS for k in items):
        raise InputError(
            "kind",
            value,
            f"must be a non-empty sequence drawn from {HISTORY_KINDS}",
            "pass e.g. kind=('constant', 'piecewise_linear')",
        )
    return tuple(dict.fromkeys(items))


def _interval(name: str, value: object, *, low: float = 0.0) -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != 2:
        raise InputError(name, value, "must be a pair (low, high)", f"pass e.g. {name}=(0.5, 2.0)")
    lo, hi = (_nonneg_float(name, v) for v in value)
    if not low < lo <= hi:
        raise InputError(name, value, f"must satisfy {low:g} < low <= high", "pass an ordered positive pair")
    return lo, hi


def _floats(bound: float) -> st.SearchStrategy[float]:
    return st.floats(-bound, bound, allow_nan=False, allow_infinity=False, allow_subnormal=False)


def _anchor(n: int, amplitude: float, min_amplitude: float) -> st.SearchStrategy[np.ndarray]:
    """phi(0): components in [-amplitude, amplitude], one of them (index j) with |phi_j(0)| >= min_amplitude."""

    @st.composite
    def draw(data: st.DrawFn) -> np.ndarray:
        v = np.array(data(st.lists(_floats(amplitude), min_size=n, max_size=n)), dtype=float)
        if min_amplitude > 0:
            j = data(st.integers(0, n - 1))
            magnitude = data(st.floats(min_amplitude, amplitude))
            negative = data(st.booleans())  # shrinks to False: +min_amplitude
            v[j] = -magnitude if negative else magnitude
        return v

    return draw()


def _member(
    kind: str, n: int, r: float, amplitude: float, min_amplitude: float, max_knots: int, max_harmonics: int
) -> st.SearchStrategy[History]:
    """One history (batch 1) of the given kind, |phi_j| <= amplitude on [-r, 0], phi(0) the anchor."""

    @st.composite
    def draw(data: st.DrawFn) -> History:
        if kind == "constant":
            return ConstantHistory(data(_anchor(n, amplitude, min_amplitude)))
        if kind == "piecewise_linear":
            knots = data(st.integers(2, max_knots))
            earlier = data(
                st.lists(st.lists(_floats(amplitude), min_size=n, max_size=n), min_size=knots - 1, max_size=knots - 1)
            )
            values = np.vstack(
                [np.array(earlier, dtype=float).reshape(knots - 1, n), data(_anchor(n, amplitude, min_amplitude))[None]]
            )
            return PiecewiseLinearHistory(np.linspace(-r, 0.0, knots), values)
        # fourier: phi(s) = phi(0) + sum_k a_k (cos(w k s) - 1) + b_k sin(w k s); |phi(0)| <= A/2 and the
        # variation <= 3 K c <= A/2 with coefficients |a_k|, |b_k| <= c = A / (6 K)
        # harmonics as a list of unit coefficient pairs, scaled once their number K is known: deleting a
        # harmonic while shrinking keeps the others' shapes, so examples shrink toward fewer harmonics
        unit = st.lists(_floats(1.0), min_size=2 * n, max_size=2 * n)
        pairs = data(st.lists(unit, min_size=1, max_size=max_harmonics))
        K = len(pairs)
        ab = np.array(pairs, dtype=float).reshape(K, 2, n).transpose(1, 0, 2)[:, None] * (amplitude / (6.0 * K))
        phi0 = data(_anchor(n, amplitude / 2.0, min_amplitude))
        return FourierHistory(phi0[None] - ab[0].sum(axis=1), ab[0], ab[1], period=2.0 * r)

    return draw()


def histories(
    *,
    n: int,
    r: float,
    batch: int = 1,
    kind: Sequence[str] | str = HISTORY_KINDS,
    max_amplitude: float = 1.0,
    min_amplitude: float = 0.0,
    max_knots: int = 4,
    max_harmonics: int = 2,
) -> st.SearchStrategy[History]:
    """Strategy for a batch of continuous initial histories ``phi_b in C([-r, 0], R^n)``, ``b < batch``.

    Every member is drawn independently (its kind from ``kind``, in that order of simplicity) and the
    members are stacked along the batch axis (:func:`seqpred_verify.stack_histories`), so the drawn
    :class:`~seqpred_verify.History` returns ``(batch, S, n)``.

    Parameters
    ----------
    n : int
        Components per member (>= 1).
    r : float
        Length of the window [-r, 0] (> 0): the largest delay the history must cover.
    batch : int
        Members per example (>= 1).
    kind : sequence of {"constant", "piecewise_linear", "fourier"}
        Allowed kinds; examples shrink toward the first.
    max_amplitude : float
        Every component satisfies ``|phi_j(s)| <= max_amplitude`` on [-r, 0].
    min_amplitude : float
        Each member has a component with ``|phi_j(0)| >= min_amplitude`` (so ``||phi||_c >= min_amplitude``):
        the member is nonzero. At most ``max_amplitude`` (``max_amplitude / 2`` with Fourier histories).
    max_knots, max_harmonics : int
        Knots of a piecewise-linear member (>= 2; equispaced on [-r, 0]) and harmonics of a Fourier
        member (>= 1; period ``2 r``).

    Raises
    ------
    InputError
        When the strategy is built with an invalid argument.
    """
    n = _int_arg("n", n, 1)
    r = positive("r", r)
    batch = _int_arg("batch", batch, 1)
    kinds = _kinds(kind)
    amplitude = positive("max_amplitude", max_amplitude)
    low = _nonneg_float("min_amplitude", min_amplitude)
    cap = amplitude / 2.0 if "fourier" in kinds else amplitude
    if low > cap:
        raise InputError(
            "min_amplitude",
            min_amplitude,
            f"must be <= {cap:g} (max_amplitude{' / 2 for Fourier histories' if 'fourier' in kinds else ''})",
            "lower min_amplitude or raise max_amplitude",
        )
    knots = _int_arg("max_knots", max_knots, 2)
    harmonics = _int_arg("max_harmonics", max_harmonics, 1)
    member = st.one_of(*[_member(k, n, r, amplitude, low, knots, harmonics) for k in kinds])
    return st.lists(member, min_size=batch, max_size=batch).map(stack_histories)


def design_window(design: StateFeedbackDesign | OutputFeedbackDesign) -> float:
    """The longest look-back of the closed loop: ``max(delta_j, d + tau)`` (every history must cover it)."""
    if not isinstance(design, (StateFeedbackDesign, OutputFeedbackDesign)):
        raise InputError(
            "design",
            design,
            "must be a StateFeedbackDesign or OutputFeedbackDesign",
            "build it with state_feedback(...) or output_feedback(...)",
        )
    return design.window


def predictor_histories(
    design: StateFeedbackDesign | OutputFeedbackDesign,
    *,
    batch: int = 1,
    kind: Sequence[str] | str = HISTORY_KINDS,
    max_amplitude: float = 1.0,
    min_amplitude: float = 0.05,
    max_knots: int = 4,
    max_harmonics: int = 2,
) -> st.SearchStrategy[History]:
    """Strategy for independent, nonzero initial histories of the predictors (and the observer).

    State feedback (sq'): blocks ``z_1..z_m``; output feedback (sqo'): ``zhat_0..zhat_m``. Each block of
    each member is an independent :func:`histories` draw with ``min_amplitude > 0``, and the blocks are
    concatenated along the component axis (``m n`` or ``(m + 1) n`` components), the layout
    :func:`seqpred_verify.simulate` takes as ``z_history``. The window is :func:`design_window`.
    Other arguments as in :func:`histories`.
    """
    r = design_window(design)
    blocks = design.blocks
    if _nonneg_float("min_amplitude", min_amplitude) <= 0:
        raise InputError(
            "min_amplitude",
            min_amplitude,
            "must be > 0 (predictor histories are nonzero)",
            "pass a positive min_amplitude such as 0.05",
        )
    block = histories(
        n=design.system.n,
        r=r,
        batch=batch,
        kind=kind,
        max_amplitude=max_amplitude,
        min_amplitude=min_amplitude,
        max_knots=max_knots,
        max_harmonics=max_harmonics,
    )
    return st.lists(block, min_size=blocks, max_size=blocks).map(concat_histories)


def _spectrum_block(n: int, complex_spectrum: bool) -> st.SearchStrategy[np.ndarray]:
    """Block-diagonal ``Lambda`` (n, n): real eigenvalues, or a leading rotation block [[a, b], [-b, a]], b != 0."""

    @st.composite
    def draw(data: st.DrawFn) -> np.ndarray:
        lam = np.diag(np.array(data(st.lists(_grid(-1.0, 1.0), min_size=n, max_size=n)), dtype=float))
        if complex_spectrum:
            b = data(_grid(0.1, 1.0))
            lam[0, 1], lam[1, 0] = b, -b
            lam[1, 1] = lam[0, 0]
        return lam

    return draw()


def _grid(low: float, high: float, step: float = 1e-3) -> st.SearchStrategy[float]:
    """Multiples of ``step`` in [low, high] (no subnormal magnitudes; shrinks toward the value nearest 0)."""
    lo, hi = math.ceil(low / step - 1e-9), math.floor(high / step + 1e-9)
    if lo > hi:
        raise InputError("range", (low, high), f"must contain a multiple of {step:g}", "widen the range")
    return st.integers(lo, hi).map(lambda i: round(i * step, 12))


def _delays(k: int, lo: float, hi: float) -> st.SearchStrategy[list[float]]:
    """``k`` distinct sorted delays on the ``DELAY_GRID`` in [lo, hi]."""
    return st.lists(_grid(lo, hi, DELAY_GRID), min_size=k, max_size=k, unique=True).map(sorted)


def _unit_matrix(n: int) -> st.SearchStrategy[np.ndarray]:
    return st.lists(_grid(-1.0, 1.0), min_size=n * n, max_size=n * n).map(
        lambda v: np.array(v, dtype=float).reshape(n, n)
    )


def lipschitz_linear_systems(
    *,
    n: int | Sequence[int] = (1, 2),
    L: float = 1.0,
    k_delays: int | Sequence[int] = (0, 1),
    complex_spectrum: bool | None = None,
    delay_range: tuple[float, float] = (0.1, 2.0),
    max_condition: float = 4.0,
) -> st.SearchStrategy[LinearField]:
    """Strategy for linear retarded fields that are ``L``-Lipschitz in the norm of (Lf).

    ``A_0 = P Lambda P^{-1}`` with ``Lambda`` real diagonal or with a rotation block (complex pair) and a
    well-conditioned ``P`` (singular values in ``[1, max_condition]``); ``A_j`` uniform in ``[-1, 1]``.
    The field is then scaled so that the certified upper bound of
    ``max_{||a_j|| <= 1} ||sum_j A_j a_j||`` (:func:`~seqpred_verify.certificates.lipschitz.lipschitz_exact_linear`)
    is exactly ``L``; scaling keeps the real/complex character of the spectrum. Examples shrink toward
    small ``n``, no delay, and the first delay of ``delay_range``.

    Parameters
    ----------
    n : int or sequence of int
        State dimensions to draw from (>= 1; a complex spectrum needs n >= 2).
    L : float
        Lipschitz constant (> 0).
    k_delays : int or sequence of int
        Numbers of delay terms to draw from (>= 0).
    complex_spectrum : bool or None
        ``True``: ``A_0`` has a complex pair; ``False``: a real spectrum; ``None``: either.
    delay_range : (float, float)
        Range of the state delays ``delta_j``.
    max_condition : float
        Largest condition number of ``P`` (>= 1).
    """
    ns = _int_choices("n", n, 1)
    L = positive("L", L)
    ks = _int_choices("k_delays", k_delays, 0)
    if not (complex_spectrum is None or isinstance(complex_spectrum, bool)):
        raise InputError("complex_spectrum", complex_spectrum, "must be True, False or None", "pass a bool or None")
    if complex_spectrum and max(ns) < 2:
        raise InputError("n", n, "must allow n >= 2 for a complex spectrum", "pass n >= 2 or complex_spectrum=False")
    lo, hi = _interval("delay_range", delay_range)
    cond = positive("max_condition", max_condition)
    if cond < 1:
        raise InputError("max_condition", max_condition, "must be >= 1", "pass a condition number >= 1")

    @st.composite
    def draw(data: st.DrawFn) -> LinearField:
        dim = data(st.sampled_from(ns if not complex_spectrum else tuple(v for v in ns if v >= 2)))
        options = (False, True) if complex_spectrum is None and dim >= 2 else (bool(complex_spectrum),)
        cplx = data(st.sampled_from(options))
        lam = data(_spectrum_block(dim, cplx))
        q1, _ = np.linalg.qr(data(_unit_matrix(dim)) + 3.0 * np.eye(dim))
        q2, _ = np.linalg.qr(data(_unit_matrix(dim)) + 3.0 * np.eye(dim))
        sv = np.array(data(st.lists(_grid(1.0, cond), min_size=dim, max_size=dim)), dtype=float)
        P = q1 @ np.diag(sv) @ q2
        A0 = P @ lam @ np.linalg.inv(P)
        k = data(st.sampled_from(ks))
        deltas = data(_delays(k, lo, hi))
        mats = [data(_unit_matrix(dim)) for _ in deltas]
        return scaled_linear_field(A0, list(zip(deltas, mats, strict=True)), L)

    return draw()


def structured_systems(
    *,
    n: int | Sequence[int] = (1, 2),
    p: int | Sequence[int] = 1,
    r: int | Sequence[int] = (0, 1),
    k_delays: int | Sequence[int] = (0, 1),
    q: int | Sequence[int] = 1,
    nonlinearities: Sequence[Nonlinearity] = _NONLINEARITIES,
    max_entry: float = 1.0,
    delay_range: tuple[float, float] = (0.1, 2.0),
) -> st.SearchStrategy[RetardedSystem]:
    """Strategy for Lur'e retarded systems built by :func:`seqpred_verify.lure_system`.

    ``x' = A_0 x + sum_j A_j x(t - delta_j) + B u + E phi(C_0 x + sum_j C_j x(t - delta_j))``, ``y = H x``,
    entries uniform in ``[-max_entry, max_entry]``, ``phi`` elementwise from ``nonlinearities``.

    Parameters
    ----------
    n, p, r, k_delays, q : int or sequence of int
        State, input, nonlinearity, delay and output counts to draw from (``r, k_delays >= 0``, ``q >= 0``).
    nonlinearities : sequence of Nonlinearity
        Candidates for each ``phi_i`` (default SIN, TANH, SAT).
    max_entry : float
        Bound of the matrix entries (> 0).
    delay_range : (float, float)
        Range of the state delays.
    """
    ns, ps = _int_choices("n", n, 1), _int_choices("p", p, 1)
    rs, ks, qs = _int_choices("r", r, 0), _int_choices("k_delays", k_delays, 0), _int_choices("q", q, 0)
    phis = tuple(nonlinearities) if isinstance(nonlinearities, Sequence) else ()
    if not phis or not all(isinstance(v, Nonlinearity) for v in phis):
        raise InputError(
            "nonlinearities", nonlinearities, "must be a non-empty sequence of Nonlinearity", "pass e.g. (SIN, TANH)"
        )
    bound = positive("max_entry", max_entry)
    lo, hi = _interval("delay_range", delay_range)

    def mat(rows: int, cols: int) -> st.SearchStrategy[np.ndarray]:
        return st.lists(_floats(bound), min_size=rows * cols, max_size=rows * cols).map(
            lambda v: np.array(v, dtype=float).reshape(rows, cols)
        )

    @st.composite
    def draw(data: st.DrawFn) -> RetardedSystem:
        dim, inputs, nl, k, outputs = (data(st.sampled_from(v)) for v in (ns, ps, rs, ks, qs))
        deltas = data(_delays(k, lo, hi))
        A0, B = data(mat(dim, dim)), data(mat(dim, inputs))
        delayed = [(dl, data(mat(dim, dim))) for dl in deltas]
        H = data(mat(outputs, dim)) if outputs else None
        if not nl:
            return lure_system(A0, B, delayed=delayed, H=H, name="drawn Lur'e system")
        E, C0 = data(mat(dim, nl)), data(mat(nl, dim))
        C_delayed = [data(mat(nl, dim)) for _ in deltas]
        phi = [data(st.sampled_from(phis)) for _ in range(nl)]
        return lure_system(
            A0, B, delayed=delayed, E=E, C0=C0, C_delayed=C_delayed, phi=phi, H=H, name="drawn Lur'e system"
        )

    return draw()


def _lipschitz_upper(system: RetardedSystem, A0: np.ndarray, extra: np.ndarray) -> float:
    """Cheap valid bound of (Lf) / (LF') for a Lur'e field whose undelayed matrix is ``A0``.

    ``max(sum_j (||A_j|| + s ||E|| ||C_j||), ||extra||)`` with ``s`` the largest slope magnitude: the sum of
    the block norms bounds their max-norm constant, and the additive argument enters by its norm.
    """
    s = system.structure
    assert s is not None
    slope = float(np.max(np.abs(np.concatenate([s.slope_min, s.slope_max])))) if s.phi else 0.0
    mats = [A0, *s.A[1:]]
    state = sum(
        float(np.linalg.norm(A, 2)) + slope * float(np.linalg.norm(s.E, 2) * np.linalg.norm(C, 2))
        for A, C in zip(mats, s.C, strict=True)
    )
    return max(state, float(np.linalg.norm(extra, 2)))


def designs(
    *,
    kind: Literal["state", "output"] = "state",
    systems: st.SearchStrategy[RetardedSystem] | None = None,
    d_range: tuple[float, float] = (0.1, 2.0),
    tau_range: tuple[float, float] = (0.1, 1.0),
    m: int | Sequence[int] = (1, 2, 3, 4),
    eps_range: tuple[float, float] = (0.05, 1.0),
) -> st.SearchStrategy[StateFeedbackDesign | OutputFeedbackDesign]:
    """Strategy for state- (Theorem 2) or output-feedback (Theorem 4) designs on Lur'e systems.

    The controller ``u = K x`` and the Luenberger gain ``L`` have entries in ``[-1, 1]``; ``L_f`` (or
    ``L_F``, ``L_h``) is a valid, generally pessimistic, upper bound of the constant of (Lf) ((LF'),
    (Lh)). No guarantee is required: ``m`` is drawn freely, so the designs exercise the API, not the
    theorems.

    Parameters
    ----------
    kind : {"state", "output"}
    systems : strategy of RetardedSystem, optional
        Lur'e systems (default :func:`structured_systems` with an output for ``kind="output"``).
    d_range, tau_range, eps_range : (float, float)
        Ranges of the input delay, the output delay and ``eps`` (``eps_range`` within (0, 1]). ``tau``
        and the spacing ``(d + tau) / m`` are multiples of :data:`DELAY_GRID`, so ``d_range`` must be at
        least ``max(m) * DELAY_GRID`` wide.
    m : int or sequence of int
        Numbers of predictors to draw from.
    """
    if kind not in ("state", "output"):
        raise InputError("kind", kind, "must be 'state' or 'output'", "pick one")
    if systems is None:
        systems = structured_systems(q=1 if kind == "output" else 0)
    elif not isinstance(systems, st.SearchStrategy):
        raise InputError(
            "systems", systems, "must be a hypothesis strategy of RetardedSystem", "pass e.g. structured_systems()"
        )
    d_lo, d_hi = _interval("d_range", d_range)
    t_lo, t_hi = _interval("tau_range", tau_range)
    e_lo, e_hi = _interval("eps_range", eps_range)
    if e_hi > 1:
        raise InputError("eps_range", eps_range, "must lie in (0, 1]", "pass e.g. (0.05, 1.0)")
    ms = _int_choices("m", m, 1)
    if d_hi - d_lo < max(ms) * DELAY_GRID:
        raise InputError(
            "d_range",
            d_range,
            f"must be at least max(m) * {DELAY_GRID:g} = {max(ms) * DELAY_GRID:g} "
            "wide (the spacing is drawn on a grid)",
            "widen d_range",
        )
    _grid(t_lo, t_hi, DELAY_GRID)  # raises InputError when tau_range holds no grid point

    @st.composite
    def draw(data: st.DrawFn) -> StateFeedbackDesign | OutputFeedbackDesign:
        system = _lure(data(systems))
        controller = linear_controller(_gain_matrix(data, system.p, system.n))
        eps, count = data(st.floats(e_lo, e_hi)), data(st.sampled_from(ms))
        tau = data(_grid(t_lo, t_hi, DELAY_GRID)) if kind == "output" else 0.0
        spacing = data(_grid((d_lo + tau) / count, (d_hi + tau) / count, DELAY_GRID))  # (d + tau) / m
        d = round(count * spacing - tau, 12)
        if kind == "output":
            return _output_design(data, system, controller, d, tau, count, eps)
        s = system.structure
        assert s is not None
        return state_feedback(system, controller, d=d, L_f=_lipschitz_upper(system, s.A[0], s.B), m=count, eps=eps)

    return draw()


def _lure(system: RetardedSystem) -> RetardedSystem:
    """A drawn system, which :func:`designs` needs with the structured form."""
    if system.structure is None:
        raise InputError(
            "systems",
            system.name,
            "must draw Lur'e systems (with a structure)",
            "build them with lure_system or structured_systems",
        )
    return system


def _gain_matrix(data: st.DrawFn, rows: int, cols: int) -> np.ndarray:
    """A drawn ``(rows, cols)`` matrix with entries in ``[-1, 1]`` (a controller or observer gain)."""
    return np.array(
        data(st.lists(st.floats(-1.0, 1.0), min_size=rows * cols, max_size=rows * cols)), dtype=float
    ).reshape(rows, cols)


def _output_design(
    data: st.DrawFn, system: RetardedSystem, controller: Controller, d: float, tau: float, m: int, eps: float
) -> OutputFeedbackDesign:
    """Output feedback (Theorem 4) with a drawn Luenberger gain and the valid bounds of (LF'), (Lh)."""
    s = system.structure
    if system.h is None or s is None or s.H is None:
        raise InputError(
            "systems",
            system.name,
            "must draw systems with an output for output feedback",
            "pass structured_systems(q=1)",
        )
    Lg = _gain_matrix(data, system.n, system.q)
    return output_feedback(
        system,
        controller,
        luenberger(system, Lg),
        d=d,
        tau=tau,
        L_F=_lipschitz_upper(system, s.A[0] - Lg @ s.H, Lg),
        L_h=float(np.linalg.norm(s.H, 2)),
        m=m,
        eps=eps,
    )
