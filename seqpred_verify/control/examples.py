"""Cases: a design with its initial data and horizon (:class:`Example`), the built-in ones by name, and users' own.

Every command and report takes an :class:`Example`: :func:`load_example` resolves a built-in name (below),
``package.module:factory`` or ``path/to/file.py:factory`` (imported from the current directory, no
``PYTHONPATH`` needed; the factory is called without arguments and returns an :class:`Example` or a bare
design, which :func:`as_example` completes with default initial data). The registry :data:`EXAMPLES` holds
only the built-in factories.

==================  ======================================================================
name                what
==================  ======================================================================
``pendulum-s1``     Section VI, state feedback (Figs. 1-2): d = 2, delta = 1, m = 4, gain 1.3
``pendulum-s2``     Section VI, state feedback (Figs. 3-4): d = 4, delta = 2, m = 8, gain 1.3
``pendulum-o1``     Section VI, output feedback (Figs. 5-6): d = tau = 1, delta = 2, m = 20,
                    gain 3.1, L = [1, 1.5]^T
``scalar-cubic``    Section V's Example (cex) with alpha(x) = -x (Theorem 5)
``linear-scalar``   x' = x + 0.5 u(t - d), alpha = -4 x: closed-loop and error rates known exactly
``chain-3``         Remark 2's strict-feedback chain with n = 3 (any n via :func:`strict_feedback_chain`)
==================  ======================================================================

The pendulum (pe)/(pen): ``J theta'' + zeta theta'(t - delta) - M g l sin theta = u(t - d)`` with
M = 0.1 kg, l = 10 m, g = 9.8 m/s^2, zeta = 0.5, ``x = (theta, theta')``, ``y = x_1(t - tau)``,
``alpha(x) = -25 (x_1 + x_2)``. Initial data as in the paper: ``x(s) = (1, 0)`` and every predictor
(and observer) ``(0.2, 0.1)`` on [-r, 0].

The designs use the constants the paper states (L_f = 1; L_F = 1.5, L_h = 1); the certificates
module checks them (they do not all survive: proofs/ERRATA.md).

Horizons: ``Example.T`` is long enough for the GAS judgement ``seqpred-verify simulate`` prints (pendulum-o1:
60 s); reports simulate ``Example.report_T`` (default ``2 T``; pendulum-o1 60 s, as the paper's reports always did).
"""

from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .._validate import positive, positive_int
from ..errors import InputError
from ..model.history import ConstantHistory, History, as_history
from ..model.system import SIN, TANH, RetardedSystem, lure_system
from .design import (
    Controller,
    Design,
    OutputFeedbackDesign,
    StateFeedbackDesign,
    linear_controller,
    luenberger,
    output_feedback,
    state_feedback,
)

__all__ = [
    "Example",
    "EXAMPLES",
    "PAPER_CASES",
    "get_example",
    "load_example",
    "as_example",
    "pendulum",
    "PENDULUM_ALPHA",
    "strict_feedback_chain",
    "scalar_cubic_system",
    "linear_scalar_system",
    "random_lure_system",
]

M_, L_, G_, ZETA = 0.1, 10.0, 9.8, 0.5
PENDULUM_ALPHA = np.array([[-25.0, -25.0]])


def pendulum(delta: float) -> RetardedSystem:
    """The pendulum (pen) with state delay ``delta`` and output ``y = x_1`` (delayed in the loop)."""
    J = M_ * L_**2
    return lure_system(
        A0=[[0.0, 1.0], [0.0, 0.0]],
        B=[[0.0], [1.0 / J]],
        delayed=[(positive("delta", delta), [[0.0, 0.0], [0.0, -ZETA / J]])],
        E=[[0.0], [G_ / L_]],
        C0=[[1.0, 0.0]],
        phi=SIN,
        H=[[1.0, 0.0]],
        name=f"pendulum (delta = {delta:g})",
        state_names=("theta", "dtheta/dt"),
        state_units=("rad", "rad/s"),
        input_names=("u",),
        input_units=("N m",),
        output_names=("y",),
        output_units=("rad",),
    )


def scalar_cubic_system() -> RetardedSystem:
    """Section V's Example (cex): ``x' = sin(x^5) / (1 + x^4) + u^3`` (no state delay)."""

    def f(x: np.ndarray, xd: np.ndarray, u: np.ndarray) -> np.ndarray:
        return np.sin(x**5) / (1.0 + x**4) + u**3

    return RetardedSystem(f=f, n=1, p=1, name="scalar cubic (cex)", state_names="x", input_names="u")


def linear_scalar_system() -> RetardedSystem:
    """``x' = x + 0.5 u``: with ``alpha = -4 x`` the delay-free loop is ``x' = -x``."""
    return lure_system(A0=[[1.0]], B=[[0.5]], H=[[1.0]], name="linear scalar")


def strict_feedback_chain(
    n: int, *, delta: float = 0.5, c: float = 0.2
) -> tuple[RetardedSystem, np.ndarray, np.ndarray]:
    """Remark 2's strict-feedback chain (lts)-(lto) and gains computed for it.

    ``x_i' = x_{i+1} + c sin(x_i(t - delta))`` (``x_{n+1} = u(t - d)``), ``y = x_1(t - tau)``; the
    nonlinearity is GLC with constant ``c``. Returns ``(system, K, L)``: the state-feedback gain ``K``
    (LQR for the chain of integrators with Q = I, R = 1) and observer gains ``L = (l_1..l_n)`` (the dual
    LQR), for the Luenberger observer with error matrix ``A - L C``. Whether they satisfy Assumptions
    1 and 2 with the nonlinearity is for :mod:`seqpred_verify.verify.checks` to decide.
    """
    import scipy.linalg  # here: the CLI and `import seqpred_verify` do not pay for it (issue #15 item 4)

    n = positive_int("n", n)
    A = np.eye(n, k=1)
    B = np.zeros((n, 1))
    B[-1, 0] = 1.0
    Cy = np.zeros((1, n))
    Cy[0, 0] = 1.0
    P = scipy.linalg.solve_continuous_are(A, B, np.eye(n), np.eye(1))
    K = -(B.T @ P)
    Po = scipy.linalg.solve_continuous_are(A.T, Cy.T, np.eye(n), np.eye(1))
    Lg = Po @ Cy.T
    system = lure_system(
        A0=A,
        B=B,
        E=c * np.eye(n),
        C_delayed={positive("delta", delta): np.eye(n)},
        phi=[SIN] * n,
        H=Cy,
        name=f"strict-feedback chain (n = {n})",
    )
    return system, K, Lg


def random_lure_system(seed: int, n: int = 10, r: int = 4) -> RetardedSystem:
    """A random Lur'e system with two state delays and ``r`` tanh channels (issue 4's benchmark size).

    ``rng = numpy.random.default_rng(seed)``, then, with ``N`` standard normal draws taken in this order:
    ``A0 = -2 I + 0.3 N``, ``A1 = 0.1 N``, ``A2 = 0.1 N`` (delays 0.5 and 1), ``B = N`` (n x 2), ``E = 0.3 N``
    (n x r), ``C0 = 0.3 N`` (r x n), ``C1 = C2 = 0.1 N`` (one draw); ``phi = tanh``. Used by
    ``benchmarks/bench_certificates.py`` and the certificate tests (with ``K = 0``).
    """
    n, r = positive_int("n", n), positive_int("r", r)
    rng = np.random.default_rng(seed)
    A0 = -2 * np.eye(n) + 0.3 * rng.standard_normal((n, n))
    A1, A2 = 0.1 * rng.standard_normal((n, n)), 0.1 * rng.standard_normal((n, n))
    B, E, C0 = rng.standard_normal((n, 2)), 0.3 * rng.standard_normal((n, r)), 0.3 * rng.standard_normal((r, n))
    return lure_system(
        A0,
        B,
        delayed=[(0.5, A1), (1.0, A2)],
        E=E,
        C0=C0,
        C_delayed=[0.1 * rng.standard_normal((r, n))] * 2,
        phi=[TANH] * r,
        name=f"random-lure-{seed}",
    )


@dataclass(frozen=True, eq=False)
class Example:
    """A case: a design, its initial data and horizons, and the words a report uses for it.

    Parameters
    ----------
    design : StateFeedbackDesign or OutputFeedbackDesign
    x_history : History or array_like
        The plant's initial history on ``[-r, 0]`` (one batch member; a constant vector is accepted).
    z_history : History or array_like
        Every predictor's (and the observer's) initial history: ``n`` components (the same for every block)
        or ``blocks * n`` (:attr:`~seqpred_verify.control.design.StateFeedbackDesign.blocks`). Default 0.
    T : float, optional
        Horizon of ``seqpred-verify simulate`` and of its GAS judgement; default ``10 (d + tau + max delta)``.
    name : str, optional
        Short name (report folders, headings); default the system's name.
    title : str, optional
        One line; default built from the design (feedback kind, d, delays, m, gain).
    description : str
        What the case is, in the user's words (the report's opening paragraph).
    reference : str
        Where the design and its data come from (``"Section VI, Figs. 1-2"``, ``"lab rig, 2024 identification"``);
        default ``"user design"``.
    notes : tuple of str
        Remarks printed in the report.
    report_T : float, optional
        Horizon of reports (default ``2 T``, so that slow modes are resolved).
    from_paper : bool
        The design and data are the paper's (reports then speak of "the paper's data" and its figures).
    paper_figures : (int, int), optional
        The paper's figure numbers the transient and prediction figures reproduce.
    source : str
        How to rebuild the case (a built-in name or ``module:factory``; set by :func:`load_example`): a case
        with a source pickles by reference, so worker processes rebuild it instead of copying its closures.
    """

    design: StateFeedbackDesign | OutputFeedbackDesign
    x_history: History
    z_history: History = field(default=0.0)  # type: ignore[assignment]
    T: float = field(default=None)  # type: ignore[assignment]
    name: str = field(default=None)  # type: ignore[assignment]
    title: str = ""
    description: str = ""
    reference: str = "user design"
    notes: tuple[str, ...] = ()
    report_T: float = field(default=None)  # type: ignore[assignment]
    from_paper: bool = False
    paper_figures: tuple[int, int] | None = None
    source: str = ""
    _root: str = field(default="", repr=False)

    def __post_init__(self) -> None:
        design = self.design
        if not isinstance(design, (StateFeedbackDesign, OutputFeedbackDesign)):
            raise InputError(
                "design",
                design,
                "must be a StateFeedbackDesign or OutputFeedbackDesign",
                "build it with state_feedback(...) or output_feedback(...)",
            )
        system = design.system
        set_ = object.__setattr__
        x = as_history("x_history", self.x_history, system.n)
        z = self.z_history
        if not (isinstance(z, History) and z.n == design.blocks * system.n):
            z = as_history("z_history", z, system.n)
        for argument, hist in (("x_history", x), ("z_history", z)):
            if hist.batch != 1:
                raise InputError(
                    argument,
                    hist,
                    f"must be one history (batch 1), got a batch of {hist.batch}",
                    "give the case's own initial data; random batches are drawn by reports and property tests",
                )
        set_(self, "x_history", x)
        set_(self, "z_history", z)
        default_T = 10.0 * (design.d + design.tau + system.max_delay)
        set_(self, "T", default_T if self.T is None else positive("T", self.T))
        set_(self, "report_T", 2.0 * self.T if self.report_T is None else positive("report_T", self.report_T))
        if self.name is None:
            set_(self, "name", system.name)
        for argument in ("name", "title", "description", "reference", "source"):
            if not isinstance(getattr(self, argument), str):
                raise InputError(argument, getattr(self, argument), "must be a string", f"pass {argument} as text")
        if not self.name.strip():
            raise InputError("name", self.name, "must not be empty", "name the case, e.g. name='my-rig'")
        if not self.title:
            set_(self, "title", _design_title(design))
        set_(self, "notes", tuple(str(n) for n in self.notes))
        if self.paper_figures is not None:
            figs = tuple(self.paper_figures)
            if len(figs) != 2 or not all(isinstance(v, int) and v >= 1 for v in figs):
                raise InputError("paper_figures", self.paper_figures, "must be two figure numbers", "pass e.g. (1, 2)")
            set_(self, "paper_figures", figs)

    def __reduce__(self) -> str | tuple[Any, ...]:
        """A case with a ``source`` pickles as that source (rebuilt where it is unpickled)."""
        if not self.source:
            return object.__reduce__(self)
        return (_rebuild, (self.source, self._root))


def _design_title(design: Design) -> str:
    system = design.system
    delays = ", ".join(f"{v:g}" for v in system.delays) or "none"
    io = f"d = {design.d:g}" + (f", tau = {design.tau:g}" if design.kind == "output" else "")
    return f"{system.name}, {design.kind} feedback: {io}, delta = {delays}, m = {design.m}, gain {design.gain:.4g}"


def as_example(obj: object, *, source: str = "", root: str = "") -> Example:
    """An :class:`Example` from an example or a bare design (a design gets default initial data, noted).

    A design alone has no initial data: the case then starts from ``x(s) = (1, ..., 1)`` with zero predictor
    and observer histories, and says so in its notes.
    """
    if isinstance(obj, Example):
        if source and not obj.source:
            return _replace(obj, source=source, _root=root)
        return obj
    if isinstance(obj, (StateFeedbackDesign, OutputFeedbackDesign)):
        n = obj.system.n
        return Example(
            obj,
            ConstantHistory(np.ones(n)),
            ConstantHistory(np.zeros(n)),
            reference=f"factory {source}" if source else "user design",
            notes=("No initial data given: x(s) = (1, ..., 1) and every predictor / observer 0 on [-r, 0].",),
            source=source,
            _root=root,
        )
    raise InputError(
        "design",
        obj,
        f"is a {type(obj).__name__}, not an Example or a design",
        "return state_feedback(...), output_feedback(...) or Example(design, x_history, ...)",
    )


def _replace(example: Example, **changes: object) -> Example:
    return dataclasses.replace(example, **changes)  # type: ignore[arg-type]


def _import(module_part: str, spec: str, root: str) -> tuple[Any, str]:
    """The module of ``module_part`` (a dotted name, importable from ``root``, or a ``.py`` path) and ``root``."""
    if module_part.endswith(".py"):
        path = os.path.abspath(os.path.join(root or os.getcwd(), module_part))
        if not os.path.isfile(path):
            raise InputError("design", spec, f"names the file {path}, which does not exist", "check the path")
        name = "seqpred_user_" + "".join(ch if ch.isalnum() else "_" for ch in path)
        if name in sys.modules:
            return sys.modules[name], ""
        loader_spec = importlib.util.spec_from_file_location(name, path)
        assert loader_spec is not None and loader_spec.loader is not None
        module = importlib.util.module_from_spec(loader_spec)
        sys.modules[name] = module
        try:
            loader_spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise
        return module, ""
    root = os.path.abspath(root or os.getcwd())
    if root not in sys.path:  # the current directory, as `python -m` would have it, without PYTHONPATH
        sys.path.insert(0, root)
    return importlib.import_module(module_part), root


def load_example(spec: str, *, root: str = "") -> Example:
    """The case named by ``spec``: a built-in name, ``package.module:factory`` or ``path/to/file.py:factory``.

    Modules are imported with ``root`` (default: the current directory) on ``sys.path``; ``factory`` (dots
    allowed, e.g. ``designs:Rig.make``) is called without arguments and must return an :class:`Example` or
    a design; it may also be an :class:`Example` or a design itself.

    Raises
    ------
    InputError
        The spec is malformed, the module cannot be imported (with the import's error), the factory is
        missing, not callable, raises (with its exception) or returns something else.
    """
    if not isinstance(spec, str):
        raise InputError("design", spec, "must be a string", "pass a built-in name or module:factory")
    if spec in EXAMPLES:
        return get_example(spec)
    module_part, sep, attr = spec.rpartition(":")
    if not sep or not module_part or not attr:
        raise InputError(
            "design",
            spec,
            f"must be one of the built-in examples ({', '.join(EXAMPLES)}), package.module:factory or "
            "path/to/file.py:factory",
            "pass e.g. pendulum-s1, mymod:make_design or designs/rig.py:make_design",
        )
    try:
        module, used_root = _import(module_part, spec, root)
    except InputError:
        raise
    except Exception as exc:  # the user's module failed to import: say which and why
        raise InputError(
            "design",
            spec,
            f"could not import {module_part!r} ({type(exc).__name__}: {exc})",
            "run from the folder that holds the module (or give a path to the .py file) and fix the import",
        ) from None
    target: Any = module
    for part in attr.split("."):
        if not hasattr(target, part):
            raise InputError("design", spec, f"{module_part!r} has no attribute {part!r}", "check the factory's name")
        target = getattr(target, part)
    made = target
    if not isinstance(target, (Example, StateFeedbackDesign, OutputFeedbackDesign)):
        if not callable(target):
            raise InputError(
                "design",
                spec,
                f"{attr} is not callable (it is of type {type(target).__name__})",
                "point at a function that returns a design or an Example",
            )
        try:
            made = target()
        except Exception as exc:  # the user's factory failed: its error, not ours
            raise InputError(
                "design", spec, f"the factory raised {type(exc).__name__}: {exc}", "fix the factory"
            ) from None
    return as_example(made, source=spec, root=used_root)


def _rebuild(source: str, root: str) -> Example:
    return load_example(source, root=root)


def _pendulum_state(name: str, d: float, delta: float, m: int, figs: tuple[int, int]) -> Example:
    sys_ = pendulum(delta)
    design = state_feedback(
        sys_, linear_controller(PENDULUM_ALPHA, "alpha = -25 (x1 + x2)"), d=d, L_f=1.0, gain=1.3, m=m
    )
    return Example(
        design,
        ConstantHistory([1.0, 0.0]),
        ConstantHistory([0.2, 0.1]),
        T=30.0,
        name=name,
        title=f"Pendulum, state feedback: d = {d:g}, delta = {delta:g}, m = {m}, gain 1.3",
        description="The inverted pendulum of the paper's Section VI under state feedback with sequential predictors.",
        reference=f"Section VI, Figs. {figs[0]}-{figs[1]}",
        notes=("L_f = 1 as the paper states (the certified value is about 1.03).",),
        from_paper=True,
        paper_figures=figs,
        source=name,
    )


def _pendulum_output() -> Example:
    sys_ = pendulum(2.0)
    design = output_feedback(
        sys_,
        linear_controller(PENDULUM_ALPHA, "alpha = -25 (x1 + x2)"),
        luenberger(sys_, [1.0, 1.5]),
        d=1.0,
        tau=1.0,
        L_F=1.5,
        L_h=1.0,
        gain=3.1,
        m=20,
    )
    return Example(
        design,
        ConstantHistory([1.0, 0.0]),
        ConstantHistory([0.2, 0.1]),
        T=60.0,
        name="pendulum-o1",
        title="Pendulum, output feedback: d = tau = 1, delta = 2, m = 20, gain 3.1, L = [1, 1.5]",
        description="The inverted pendulum of the paper's Section VI under output feedback (a Luenberger observer "
        "of the delayed angle) with sequential predictors.",
        reference="Section VI, Figs. 5-6",
        notes=(
            "Observer sign: + L (y - xhat_1) (the paper prints -; see proofs/ERRATA.md).",
            "L_F = 1.5 as the paper states (not a valid Lipschitz constant: see proofs/ERRATA.md).",
        ),
        report_T=60.0,
        from_paper=True,
        paper_figures=(5, 6),
        source="pendulum-o1",
    )


def _scalar_cubic() -> Example:
    design = state_feedback(
        scalar_cubic_system(), Controller(lambda x: -x, name="alpha = -x"), d=0.25, L_f=5.0, eps=1.0, m=10
    )
    return Example(
        design,
        ConstantHistory([1.0]),
        ConstantHistory([0.0]),
        T=40.0,
        name="scalar-cubic",
        title="Scalar non-affine system (cex), alpha(x) = -x, d = 0.25, m = 10 (Theorem 5)",
        description="Section V's example of a system that is not affine in the input, x' = sin(x^5)/(1 + x^4) + "
        "u^3(t - d), with the delay-free law alpha(x) = -x.",
        reference="Section V, Example",
        notes=(
            "The paper gives no delay, m or initial data; d = 0.25, m = 10 > (L_f + 1)^2 d = 9 and x(s) = 1 are "
            "chosen here.",
            "L_f = sup |d/dx sin(x^5)/(1+x^4)| = 5 (approached as |x| -> inf).",
            "The closed loop is GAS but not exponentially stable (x' ~ -x^3 near 0).",
        ),
        source="scalar-cubic",
    )


def _linear_scalar() -> Example:
    design = state_feedback(
        linear_scalar_system(), linear_controller([[-4.0]], "alpha = -4 x"), d=1.0, L_f=1.0, eps=1.0, m=5
    )
    return Example(
        design,
        ConstantHistory([1.0]),
        ConstantHistory([0.0]),
        T=20.0,
        name="linear-scalar",
        title="x' = x + 0.5 u(t - 1), alpha = -4x, m = 5 (Theorem 1)",
        description="A linear reference system whose rates are known exactly (Lambert W).",
        reference="reference system",
        notes=("Error dynamics e_1' = e_1 - 2 e_1(t - 0.2): rate from the Lambert W function.",),
        source="linear-scalar",
    )


def _chain3() -> Example:
    sys_, K, Lg = strict_feedback_chain(3)
    design = output_feedback(
        sys_,
        linear_controller(K, "LQR gain"),
        luenberger(sys_, Lg),
        d=0.5,
        tau=0.5,
        L_F=float(np.linalg.norm(Lg)) + 2.0,
        L_h=1.0,
        eps=0.5,
        m=40,
    )
    return Example(
        design,
        ConstantHistory([0.5, 0.0, 0.0]),
        ConstantHistory([0.0, 0.0, 0.0]),
        T=30.0,
        name="chain-3",
        title="Remark 2 strict-feedback chain, n = 3, d = tau = 0.5",
        description="Remark 2's strict-feedback chain with LQR state and observer gains.",
        reference="Remark 2",
        notes=("L_F here is a rough value for the gain; check_assumptions gives certified bounds.",),
        source="chain-3",
    )


EXAMPLES: dict[str, Callable[[], Example]] = {
    "pendulum-s1": lambda: _pendulum_state("pendulum-s1", 2.0, 1.0, 4, (1, 2)),
    "pendulum-s2": lambda: _pendulum_state("pendulum-s2", 4.0, 2.0, 8, (3, 4)),
    "pendulum-o1": _pendulum_output,
    "scalar-cubic": _scalar_cubic,
    "linear-scalar": _linear_scalar,
    "chain-3": _chain3,
}


PAPER_CASES = ("pendulum-s1", "pendulum-s2", "pendulum-o1", "scalar-cubic")
"""The paper's cases (``seqpred-verify reproduce``), in the order it builds them (the pendulum of Section VI first)."""


def get_example(name: str) -> Example:
    """Return the built-in example called ``name`` (see the module docstring; :func:`load_example` also takes
    ``module:factory``)."""
    if not isinstance(name, str) or name not in EXAMPLES:
        raise InputError("name", name, f"must be one of {sorted(EXAMPLES)}", "pick a listed example")
    return EXAMPLES[name]()
