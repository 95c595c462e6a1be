"""Trace a user's plain-numpy function into straight-line scalar code that numba compiles.

The function is called once on *tracer arrays*: numpy object arrays (:class:`Traced`) whose entries are
symbolic scalars (:class:`Sym`). Indexing, reshaping, stacking and broadcasting are numpy's own; every
ufunc (``+``, ``*``, ``**``, ``@``, ``np.sin``, ``np.clip``, ``np.maximum``, comparisons, ...) and
``np.where`` records one scalar operation per entry (:meth:`Traced.__array_ufunc__`), with constants
folded. The recorded graph becomes a Python function over the columns of one work matrix (:func:`trace`):
a row per scalar argument, a column per point at which to evaluate (predictor blocks and trajectories side
by side), one loop over the columns around straight-line scalar code. It runs as plain Python for a check
against the function itself and compiles with ``numba.njit`` into the kernel, where LLVM's loop vectoriser
turns the loop into vector instructions (sine included: see :class:`TracedFunction`).

What cannot be traced stops the trace with :class:`TraceBlocked`, naming the construct and the user's
source line: a branch on a state value (``if``, ``and``/``or``, ``bool()``), a conversion to a Python
number (``float()``, ``math.sin``), a dict or set keyed by a state value, or a library call that rejects
object arrays (``np.linalg``, scipy). A function whose traced code differs from it on random probes
(it depends on something other than its arguments: random numbers, global state) is refused too.
"""

from __future__ import annotations

import math
import os
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SeqpredError

__all__ = ["Sym", "Traced", "TraceBlocked", "TracedFunction", "trace", "apply", "apply_all"]

_HERE = os.path.abspath(__file__)
_NUMPY_DIR = os.path.dirname(os.path.abspath(np.__file__))

#: Ufuncs written as operators (the rest become ``np.<name>(...)``, which numba compiles on scalars).
_BINARY_OPS = {
    "add": "+", "subtract": "-", "multiply": "*", "true_divide": "/", "divide": "/", "power": "**",
    "greater": ">", "greater_equal": ">=", "less": "<", "less_equal": "<=", "equal": "==", "not_equal": "!=",
}  # fmt: skip
_UNARY_METHODS = (
    "sin cos tan arcsin arccos arctan sinh cosh tanh arcsinh arccosh arctanh exp expm1 exp2 log log1p log2 log10 "
    "sqrt cbrt square reciprocal sign floor ceil rint trunc absolute negative positive conjugate deg2rad rad2deg"
).split()


class TraceBlocked(SeqpredError):
    """The function does something a trace cannot record; ``construct`` says what, ``where`` the source line."""

    def __init__(self, construct: str, where: str = "") -> None:
        self.construct, self.where = construct, where
        super().__init__(f"{construct} at {where}" if where else construct)


class Sym:
    """A symbolic scalar: an input entry, or an operation (a ufunc name) on earlier symbols and constants."""

    __slots__ = ("op", "args")

    def __init__(self, op: str, args: tuple[Any, ...]) -> None:
        self.op, self.args = op, args

    def __bool__(self) -> bool:
        raise TraceBlocked("a branch on a state value (if/while, and/or, or bool() of an array entry)")

    def __float__(self) -> float:
        raise TraceBlocked("a conversion of a state value to a Python number (float(), int(), math.* functions)")

    __int__ = __index__ = __complex__ = __float__  # type: ignore[assignment]

    def __hash__(self) -> int:
        raise TraceBlocked("a Python dict lookup or set keyed by a state value")

    def __neg__(self) -> Any:
        return apply("negative", self)

    def __pos__(self) -> Any:
        return self

    def __abs__(self) -> Any:
        return apply("absolute", self)


def _binary(name: str) -> tuple[Callable[..., Any], Callable[..., Any]]:
    return (lambda a, b: apply(name, a, b)), (lambda a, b: apply(name, b, a))


for _name, _dunder in [("add", "add"), ("subtract", "sub"), ("multiply", "mul"), ("true_divide", "truediv"),
                       ("power", "pow"), ("matmul", "matmul")]:  # fmt: skip
    _f, _r = _binary("multiply" if _name == "matmul" else _name)
    setattr(Sym, f"__{_dunder}__", _f)
    setattr(Sym, f"__r{_dunder}__", _r)
for _name, _dunder in [("greater", "gt"), ("greater_equal", "ge"), ("less", "lt"), ("less_equal", "le")]:
    setattr(Sym, f"__{_dunder}__", _binary(_name)[0])
for _name in _UNARY_METHODS + ["arctan2", "hypot", "maximum", "minimum", "fmax", "fmin"]:
    setattr(Sym, _name, (lambda name: lambda *a: apply(name, *a))(_name))  # what numpy's object loops call


def apply(op: str, *args: Any) -> Any:
    """The scalar ``op(*args)``: a number when every argument is one (folded with numpy), else a :class:`Sym`."""
    if not any(isinstance(a, Sym) for a in args):
        return getattr(np, op)(*[np.float64(a) if not isinstance(a, np.bool_ | bool) else a for a in args])
    if op == "multiply" and any(_is(a, 0.0) for a in args):
        return 0.0
    if op == "multiply" and _is(args[0], 1.0):
        return args[1]
    if op in ("multiply", "true_divide", "power") and _is(args[1], 1.0):
        return args[0]
    if op == "add" and _is(args[0], 0.0):
        return args[1]
    if op in ("add", "subtract") and _is(args[1], 0.0):
        return args[0]
    return Sym(op, tuple(a if isinstance(a, Sym) else _number(a) for a in args))


def _is(a: Any, v: float) -> bool:
    return not isinstance(a, Sym) and float(a) == v and not isinstance(a, np.bool_ | bool)


def _number(a: Any) -> float | bool:
    if isinstance(a, bool | np.bool_):
        return bool(a)
    if isinstance(a, complex | np.complexfloating):
        raise TraceBlocked("complex arithmetic (the state is real)")
    return float(a)


class Traced(np.ndarray):
    """An object array of :class:`Sym` entries and numbers whose ufuncs record scalar operations."""

    def __array_ufunc__(self, ufunc: Any, method: str, *inputs: Any, **kwargs: Any) -> Any:
        if kwargs.get("out") is not None:
            raise TraceBlocked(f"np.{ufunc.__name__}(..., out=...) writing into an array")
        kwargs.pop("out", None)
        arrays = [np.asarray(i, dtype=object) for i in inputs]
        if ufunc.__name__ in ("matmul", "dot", "vecdot"):
            return np.asarray(getattr(ufunc, method)(*arrays, **kwargs), dtype=object).view(Traced)
        name = "true_divide" if ufunc.__name__ == "divide" else ufunc.__name__
        if name == "clip":
            return np.asarray(apply_all("minimum", apply_all("maximum", arrays[0], arrays[1]), arrays[2])).view(Traced)
        scalar = np.frompyfunc(lambda *a: apply(name, *a), ufunc.nin, 1)
        kwargs.pop("dtype", None)
        if method == "reduce":
            return _reduce(scalar, arrays[0], kwargs.get("axis", 0), bool(kwargs.get("keepdims", False)))
        return np.asarray(getattr(scalar, method)(*arrays, **kwargs), dtype=object).view(Traced)

    def __array_function__(self, func: Any, types: Any, args: Any, kwargs: Any) -> Any:
        if func is np.where and len(args) == 3:
            return apply_all("where", *args).view(Traced)
        if func in (np.linalg.solve, np.linalg.inv, np.linalg.det, np.linalg.eig, np.linalg.norm):
            raise TraceBlocked(f"np.linalg.{func.__name__} (not elementwise arithmetic)")
        result = super().__array_function__(func, (np.ndarray,), args, kwargs)
        return result.view(Traced) if isinstance(result, np.ndarray) and result.dtype == object else result


def _reduce(scalar: Any, arr: np.ndarray, axis: Any, keepdims: bool) -> Traced:
    """A reduction over one axis, several or all (numpy's object reductions take one axis at a time)."""
    axes = tuple(range(arr.ndim)) if axis is None else tuple(np.atleast_1d(axis) % max(arr.ndim, 1))
    rest = [s for i, s in enumerate(arr.shape) if i not in axes]
    moved = np.moveaxis(arr, axes, tuple(range(-len(axes), 0))).reshape(*rest, -1)
    out = np.asarray(scalar.reduce(moved, axis=-1), dtype=object)
    return (np.expand_dims(out, axes) if keepdims else out).view(Traced)


def apply_all(op: str, *arrays: Any) -> np.ndarray:
    """``op`` entry by entry over broadcast object arrays."""
    plain = [np.asarray(a, dtype=object) for a in arrays]
    return np.asarray(np.frompyfunc(lambda *a: apply(op, *a), len(arrays), 1)(*plain), dtype=object)


def _where(exc: BaseException) -> str:
    """The innermost source line of the traced call outside numpy and this module: ``file.py:12``."""
    frames = [
        f
        for f in traceback.extract_tb(exc.__traceback__)
        if os.path.abspath(f.filename) != _HERE and not os.path.abspath(f.filename).startswith(_NUMPY_DIR)
    ]
    if not frames:
        return ""
    f = frames[-1]
    return f"{os.path.basename(f.filename)}:{f.lineno}"


@dataclass(frozen=True)
class TracedFunction:
    """A traced function as Python source: ``name(S, w0, w1)`` evaluates columns ``w0 .. w1 - 1`` of the work
    matrix ``S``.

    Argument ``a`` of the function is read from rows ``rows[a] + r`` of ``S`` (``r`` the entry's flat index in
    its shape), column ``w`` holding one evaluation point; entry ``i`` of the result goes to row ``out_row +
    i``. One array for every argument keeps the kernel's loops light (few array descriptors live at once) and
    lets LLVM vectorise the loop over the columns. Sines are written ``_sin(x)``, each preceded by ``far +=
    _far(x)``, and the function returns ``far``: the kernel binds ``_sin`` to a polynomial sine that
    vectorises and ``_far`` to a count of arguments outside its range (``|x| > 1e5`` or not finite), and
    re-runs the call with libm's sine when the count is not zero (its one-lane width binds libm's sine and a
    zero count); :meth:`python` binds numpy's sine and a zero count.

    Attributes
    ----------
    name : str
    source : str
        The function's text (plain Python over ``np``, ``_sin``, ``_far`` and scalars; numba compiles it
        unchanged).
    inputs : tuple of tuple of int
        The shapes of its array arguments (without the batch axis).
    n_out : int
        Entries written to the result rows.
    rows : tuple of int
        The first row of each argument in ``S``.
    out_row : int
        The first row of the result.
    """

    name: str
    source: str
    inputs: tuple[tuple[int, ...], ...]
    n_out: int
    rows: tuple[int, ...]
    out_row: int

    def python(self) -> Callable[..., int]:
        """The function as plain Python with numpy's sine."""
        space: dict[str, Any] = {"np": np, "math": math, "_sin": np.sin, "_far": lambda x: 0}
        exec(compile(self.source, f"<traced {self.name}>", "exec"), space)
        return space[self.name]  # type: ignore[no-any-return]

    def evaluate(self, *args: np.ndarray) -> np.ndarray:
        """The traced code (:meth:`python`) at the points of ``args`` (the batch axis first): (points, n_out)."""
        points = args[0].shape[0]
        sizes = [math.prod(s) for s in self.inputs]
        ends = [r + z for r, z in zip(self.rows, sizes, strict=True)] + [self.out_row + self.n_out]
        S = np.zeros((max(ends), points))
        for row, size, arg in zip(self.rows, sizes, args, strict=True):
            S[row : row + size] = arg.reshape(points, size).T
        self.python()(S, 0, points)
        return S[self.out_row : self.out_row + self.n_out].T.copy()


def trace(
    func: Callable[..., Any],
    name: str,
    shapes: Sequence[tuple[int, ...]],
    n_out: int,
    rows: Sequence[int] | None = None,
    out_row: int | None = None,
) -> TracedFunction:
    """Trace ``func`` called on one batch member (a leading batch axis of 1) with arguments of ``shapes``.

    ``rows``, ``out_row``: where its arguments and its result lie in the work matrix (:class:`TracedFunction`),
    by default one after another and the result after them. Raises :class:`TraceBlocked` naming what stopped
    the trace and where.
    """
    sizes = [math.prod(s) for s in shapes]
    first = tuple(rows) if rows is not None else tuple(int(r) for r in np.cumsum([0, *sizes])[:-1])
    out_first = sum(sizes) if out_row is None else out_row
    args = []
    for a, shape in enumerate(shapes):
        arr = np.empty((1, *shape), dtype=object)
        for flat_index, idx in enumerate(np.ndindex(*shape)):
            arr[(0, *idx)] = Sym("in", (first[a] + flat_index,))
        args.append(arr.view(Traced))
    try:
        out = func(*args)
        flat = np.asarray(out, dtype=object)
    except TraceBlocked as exc:
        raise TraceBlocked(exc.construct, _where(exc)) from None
    except Exception as exc:  # a library call that does not take object arrays, or a failure of its own
        raise TraceBlocked(f"a call that raised {type(exc).__name__}: {exc}", _where(exc)) from None
    if flat.shape != (1, n_out):
        raise TraceBlocked(f"an output of shape {flat.shape} for one batch member (expected (1, {n_out}))")
    return TracedFunction(name, _codegen(name, flat[0], out_first), tuple(map(tuple, shapes)), n_out, first, out_first)


def _codegen(name: str, outputs: np.ndarray, out_row: int) -> str:
    """One loop over the columns around straight-line code: an assignment per operation, in dependency order,
    shared subexpressions once."""
    lines: list[str] = []
    names: dict[int, str] = {}

    def emit(v: Any) -> str:
        if not isinstance(v, Sym):
            if v is None:
                raise TraceBlocked("an output entry that was never assigned (np.empty without a value)")
            return _literal(v)
        key = id(v)
        if key in names:
            return names[key]
        stack = [(v, False)]
        while stack:  # iterative post-order: deep expressions do not hit Python's recursion limit
            node, ready = stack.pop()
            if id(node) in names:
                continue
            subs = [a for a in node.args if isinstance(a, Sym)] if node.op != "in" else []
            if not ready and any(id(s) not in names for s in subs):
                stack.append((node, True))
                stack.extend((s, False) for s in subs if id(s) not in names)
                continue
            var = f"v{len(names)}"
            names[id(node)] = var
            if node.op == "sin":
                lines.append(f"        far += _far({_operand(node.args[0], names)})")
            lines.append(f"        {var} = {_expr(node, names)}")
        return names[key]

    body = [f"        S[{out_row + i}, w] = {emit(v)}" for i, v in enumerate(outputs)]
    return "\n".join([f"def {name}(S, w0, w1):", "    far = 0", "    for w in range(w0, w1):", *lines, *body,
                      "    return far", ""])  # fmt: skip


def _operand(x: Any, names: dict[int, str]) -> str:
    return names[id(x)] if isinstance(x, Sym) else _literal(x)


def _literal(v: Any) -> str:
    """Source text of a constant; non-finite floats as ``np.nan`` / ``np.inf`` (``repr`` gives bare names)."""
    if isinstance(v, bool | np.bool_):
        return repr(bool(v))
    x = float(_number(v))
    if np.isnan(x):
        return "np.nan"
    return repr(x) if np.isfinite(x) else ("np.inf" if x > 0 else "(-np.inf)")


#: Constant exponents ``2 <= e <= _POW_MAX`` are written as integer powers: numba multiplies them out (``x ** 5``
#: costs three multiplications, within a few ulp of numpy's ``pow``), where a float exponent calls libm's ``pow``
#: (27 ns each against under 1 ns here, measured; scalar-cubic's ``f`` has three per call).
_POW_MAX = 8


def _small_int(v: Any) -> bool:
    return not isinstance(v, Sym | bool | np.bool_) and float(v).is_integer() and 2 <= float(v) <= _POW_MAX


def _expr(node: Sym, names: dict[int, str]) -> str:
    if node.op == "in":
        return f"S[{node.args[0]}, w]"
    a = [_operand(x, names) for x in node.args]
    if node.op == "power" and _small_int(node.args[1]):
        return f"({a[0]} ** {int(node.args[1])})"
    if node.op in _BINARY_OPS:
        return f"({a[0]} {_BINARY_OPS[node.op]} {a[1]})"
    if node.op == "negative":
        return f"(-{a[0]})"
    if node.op == "where":
        return f"({a[1]} if {a[0]} else {a[2]})"
    if node.op == "absolute":
        return f"abs({a[0]})"
    if node.op == "sin":
        return f"_sin({a[0]})"
    return f"np.{node.op}({', '.join(a)})"
