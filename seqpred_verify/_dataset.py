"""Results as NetCDF files: named arrays on named dimensions, with attributes.

Why NetCDF: a control engineer opens it without this package -- MATLAB (``ncread``, ``ncinfo``), Python
(xarray, netCDF4, scipy), Julia (NCDatasets.jl), R (ncdf4), ncview, Panoply -- and a file says what
its arrays are (dimension names such as ``member``, ``t``, ``state``; attributes for the scalars).
The classic format (NetCDF-3, 64-bit offsets) is written and read by :class:`scipy.io.netcdf_file`,
so saving needs no dependency beyond scipy; xarray and pandas (``pip install seqpred-verify[io]``) are
needed only for :meth:`DatasetIO.to_xarray` and :meth:`DatasetIO.to_pandas`. (npz + JSON opens only
in numpy; Parquet holds tables, not the ``(member, t, block, state)`` arrays of a closed loop.)

A result type opts in by deriving from :class:`DatasetIO` and declaring a :class:`Layout`. Its
dataclass fields are then stored by what they hold:

* an array -> a variable with the dimensions the layout names (``x`` on ``(member, t, state)``);
* a number or a string -> a global attribute of that name (an enum field, such as a status code, by its
  value; the field's type makes it the member again); anything else (``None``, a bool, a tuple,
  a dict such as a check's evidence, an array inside it, a non-finite float, a dataclass or an enum of
  this package) -> an attribute holding JSON that reads back to the same Python value (arrays, non-finite
  floats and dataclasses as tagged objects such as ``{"__float__": "nan"}``; a list is read back as a
  tuple where the field's type is one); its name is listed in the attribute ``seqpred_json``;
* a nested dataclass (``raw``, a ``DDEResult``) -> its fields under dotted names (``raw.status``);
* a tuple of dataclasses (a sweep's ``records``) -> one variable per field on a dimension named after
  the tuple (a table: floats with ``None`` are stored as NaN and the ``None`` positions in the
  attribute ``seqpred_none``; strings as UTF-8 character arrays, as xarray writes them);
* a field the layout derives from others (``raw.y`` is ``[x, z]``) is not stored twice: it is checked
  to equal the recipe's value when written (else it is stored) and rebuilt when read.

NetCDF-3 has no boolean, no 64-bit integer and no zero-length fixed dimension: booleans are ``int8``
with the attribute ``dtype = "bool"`` (xarray's convention, so xarray reads them as bool), 64-bit
integers that fit are ``int32`` with ``seqpred_dtype = "int64"``, and arrays with a zero-length axis
are recorded (name, dimensions, shape, dtype) in the attribute ``seqpred_empty``. Every file carries
``seqpred_type`` (the class), ``seqpred_format`` and ``source`` (the package version).

MATLAB reads arrays in column-major order, so ``ncread("run.nc", "x")`` of an ``x`` stored on
``(member, t, state)`` has size ``n x S x B``; ``permute(x, ndims(x):-1:1)`` restores the order.
"""

from __future__ import annotations

import dataclasses
import enum
import importlib
import json
import math
import os
import types
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar, Self

import numpy as np

from ._version import __version__
from .errors import InputError

__all__ = ["Layout", "Variable", "Dataset", "DatasetIO", "write_netcdf", "read_netcdf", "encode", "decode"]

FORMAT = 1
"""Version of the file layout; a file of a later format is refused."""
_INT32 = np.iinfo(np.int32)


@dataclass(frozen=True)
class Variable:
    """One named array on named dimensions.

    Attributes
    ----------
    dims : tuple of str
    data : ndarray
        Any numeric, boolean or string dtype.
    none_at : tuple of int
        Flat positions that hold ``None`` (stored as NaN), for a table column of optional floats.
    json : bool
        Each entry of ``data`` (a string array) is a JSON text (a table column of other values).
    """

    dims: tuple[str, ...]
    data: np.ndarray
    none_at: tuple[int, ...] = ()
    json: bool = False


@dataclass(frozen=True)
class Dataset:
    """Named variables and global attributes: what one file holds.

    Attributes
    ----------
    variables : dict of str to Variable
    attrs : dict of str to object
        Strings and finite numbers are stored as NetCDF attributes; other values as tagged JSON.
    """

    variables: dict[str, Variable]
    attrs: dict[str, Any]


@dataclass(frozen=True)
class Layout:
    """How a result type maps onto a :class:`Dataset`.

    Attributes
    ----------
    dims : mapping of str to tuple of str
        Dimension names of each array field (dotted for nested ones: ``"raw.y"``). An array without an
        entry gets ``<name>_0``, ``<name>_1``, ...
    derived : mapping of str to callable
        Fields rebuilt from the stored variables when read, ``recipe(variables) -> array``; each is stored
        anyway when the recipe does not reproduce it exactly.
    coords : callable, optional
        ``coords(result) -> {dim: values}``: coordinate variables for dimensions that have no field of their
        own (``member = 0..B-1``, ``state = 1..n``); they label the arrays in xarray and the columns in pandas.
    index : tuple of str
        The dimensions that index the rows of :meth:`DatasetIO.to_pandas`.
    external : tuple of str
        Fields holding objects with functions (a result's ``system``): the file describes them by their plain
        fields (name, dimensions, delays, names and units) and :meth:`DatasetIO.load` restores the field's
        default, or the object passed to it, checked against that description.
    given : mapping of str to str
        Keywords of :meth:`DatasetIO.load` and the dotted fields they supply (``design`` -> ``spec.design``).
    rebuild : mapping of str to callable
        For an external field that no keyword supplies: ``rebuild(description)`` -> the object, or ``None``
        when it cannot be rebuilt safely (a sweep's built-in example is rebuilt from its name; a user's
        ``module:factory`` is never imported from a file).
    """

    dims: Mapping[str, tuple[str, ...]]
    derived: Mapping[str, Callable[[Mapping[str, np.ndarray]], np.ndarray]] = field(default_factory=dict)
    coords: Callable[[Any], Mapping[str, np.ndarray]] | None = None
    index: tuple[str, ...] = ()
    external: tuple[str, ...] = ()
    given: Mapping[str, str] = field(default_factory=dict)
    rebuild: Mapping[str, Callable[[Mapping[str, Any]], Any]] = field(default_factory=dict)


# --------------------------------------------------------------------------------------------- tagged JSON
_SCALARS = (bool, str, np.bool_, int, np.integer, float, np.floating)


def _class_ref(value: Any, where: str, what: str, fix: str) -> str:
    """``module:qualname`` of ``value``'s class, which must be this package's (a file restores nothing else)."""
    cls = type(value)
    if not cls.__module__.startswith("seqpred_verify."):
        raise InputError(where, value, f"is {what} from outside seqpred_verify", fix)
    return f"{cls.__module__}:{cls.__qualname__}"


def _scalar_json(value: Any) -> Any:
    """``None``, a bool, string or number (numpy's included); a non-finite float as ``{"__float__": "nan"}``."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    v = float(value)
    return v if math.isfinite(v) else {"__float__": repr(v)}


def _array_json(value: np.ndarray, where: str) -> dict[str, Any]:
    if value.dtype.kind not in "biufU":
        raise InputError(where, value, f"has dtype {value.dtype}, which a file cannot hold", "store numbers")
    flat = [_to_json(v, where) for v in value.ravel().tolist()]
    return {"__ndarray__": flat, "dtype": value.dtype.str, "shape": list(value.shape)}


def _mapping_json(value: Mapping[Any, Any], where: str) -> dict[str, Any]:
    if not all(isinstance(k, str) for k in value):
        raise InputError(where, value, "must have string keys to be saved", "use string keys")
    return {k: _to_json(v, f"{where}[{k!r}]") for k, v in value.items()}


def _dataclass_json(value: Any, where: str) -> dict[str, Any]:
    ref = _class_ref(value, where, "a dataclass", "store plain values")
    fields = {f.name: _to_json(getattr(value, f.name), f"{where}.{f.name}") for f in dataclasses.fields(value)}
    return {"__dataclass__": ref, "fields": fields}


def _to_json(value: Any, where: str) -> Any:
    """A JSON-able image of ``value`` that :func:`_from_json` turns back into an equal value."""
    if isinstance(value, enum.Enum):
        return {"__enum__": _class_ref(value, where, "an enum", "store its value"), "name": value.name}
    if value is None or isinstance(value, _SCALARS):
        return _scalar_json(value)
    if isinstance(value, np.ndarray):
        return _array_json(value, where)
    if isinstance(value, (list, tuple)):
        return [_to_json(v, where) for v in value]
    if isinstance(value, Mapping):
        return _mapping_json(value, where)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return _dataclass_json(value, where)
    if callable(value):
        return {"__callable__": f"{getattr(value, '__module__', '?')}:{getattr(value, '__qualname__', '?')}"}
    raise InputError(where, value, f"is a {type(value).__name__}, which a file cannot hold", "store plain values")


def _seqpred_class(ref: str, where: str, kind: str = "dataclass") -> type:
    """The class ``module:qualname`` of this package (nothing outside it is imported from a file)."""
    module, _, qualname = ref.partition(":")
    if not module.startswith("seqpred_verify."):
        raise InputError(where, ref, "names a class outside seqpred_verify", "the file was not written by this package")
    obj: Any = importlib.import_module(module)
    for part in qualname.split("."):
        obj = getattr(obj, part, None)
    ok = dataclasses.is_dataclass(obj) if kind == "dataclass" else issubclass(obj, enum.Enum)
    if not (isinstance(obj, type) and ok):
        raise InputError(where, ref, f"names no {kind} of this version of seqpred_verify", "upgrade the package")
    return obj


def _from_json(value: Any, where: str) -> Any:
    if isinstance(value, list):
        return [_from_json(v, where) for v in value]
    if not isinstance(value, dict):
        return value
    keys = set(value)
    if keys == {"__float__"}:
        return float(value["__float__"])
    if keys == {"__ndarray__", "dtype", "shape"}:
        flat = [_from_json(v, where) for v in value["__ndarray__"]]
        return np.array(flat, dtype=np.dtype(value["dtype"])).reshape(value["shape"])
    if keys == {"__dataclass__", "fields"}:
        cls = _seqpred_class(value["__dataclass__"], where)
        fields = {k: _from_json(v, f"{where}.{k}") for k, v in value["fields"].items()}
        hints = _hints(cls)
        return cls(**{k: tuple(v) if isinstance(v, list) and _is_tuple(hints.get(k)) else v for k, v in fields.items()})
    if keys == {"__enum__", "name"}:
        return _seqpred_class(value["__enum__"], where, "enum")[value["name"]]  # type: ignore[index]
    if keys == {"__callable__"}:
        return CallableRef(value["__callable__"])
    return {k: _from_json(v, f"{where}[{k!r}]") for k, v in value.items()}


@dataclass(frozen=True)
class CallableRef:
    """A function that a file names (``module:qualname``) but does not hold; it is never imported from a file."""

    ref: str


def dumps(value: Any, where: str = "value") -> str:
    """Tagged, strict JSON text of ``value`` (NaN and infinities, arrays, tuples and dataclasses kept)."""
    return json.dumps(_to_json(value, where), allow_nan=False, ensure_ascii=False)


def loads(text: str, where: str = "value") -> Any:
    """The value :func:`dumps` wrote."""
    return _from_json(json.loads(text), where)


# ---------------------------------------------------------------------------------------- NetCDF-3 files
def _native_attr(value: Any) -> bool:
    if isinstance(value, enum.Enum):
        return False
    if isinstance(value, str):
        return True
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, (int, np.integer)):
        return _INT32.min <= int(value) <= _INT32.max
    return isinstance(value, (float, np.floating)) and math.isfinite(float(value))


def _attr_out(value: Any) -> Any:
    if isinstance(value, str):
        return value.encode("utf-8")
    if isinstance(value, (int, np.integer)):
        return np.int32(value)
    return np.float64(value)


def _attr_in(value: Any) -> Any:
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.ndarray):
        value = value.ravel()[0]
    if isinstance(value, np.integer):
        return int(value)
    return float(value)


def _chars(data: np.ndarray) -> np.ndarray:
    """UTF-8 character array ``(..., width)`` of a string array."""
    encoded = np.char.encode(data.astype(str), "utf-8")
    width = max(1, max((len(b) for b in encoded.ravel()), default=1))
    return np.asarray(encoded, dtype=f"S{width}").view("S1").reshape(data.shape + (width,))


def _strings(chars: np.ndarray) -> np.ndarray:
    width = chars.shape[-1]
    joined = np.ascontiguousarray(chars).view(f"S{width}").reshape(chars.shape[:-1])
    return np.char.decode(joined, "utf-8").astype(str)


def _file_variable(name: str, var: Variable) -> tuple[np.ndarray, tuple[str, ...], dict[str, bytes]]:
    """The array, dimensions and attributes NetCDF-3 stores for ``var`` (the dtype conventions above)."""
    data, dims, attrs = var.data, var.dims, {}
    if var.json:
        attrs["seqpred_json"] = b"true"
    if var.none_at:
        attrs["seqpred_none"] = dumps(list(var.none_at)).encode()
    kind = data.dtype.kind
    if kind == "b":
        return data.astype(np.int8), dims, {**attrs, "dtype": b"bool"}
    if kind == "u" or (kind == "i" and data.dtype.itemsize > 4):
        if data.size and (data.min() < _INT32.min or data.max() > _INT32.max):
            raise InputError(name, data, "holds integers beyond 32 bits, which NetCDF-3 cannot", "store them as floats")
        return data.astype(np.int32), dims, {**attrs, "seqpred_dtype": data.dtype.str.encode()}
    if kind == "U":
        return _chars(data), dims + (f"{name}.strlen",), {**attrs, "_Encoding": b"utf-8"}
    if kind not in "if":
        raise InputError(name, data, f"has dtype {data.dtype}, which NetCDF-3 cannot hold", "store numbers or strings")
    return data, dims, attrs


def write_netcdf(path: str | os.PathLike[str], ds: Dataset) -> None:
    """Write ``ds`` to a NetCDF-3 (64-bit offset) file at ``path``; an existing file is replaced atomically.

    Raises
    ------
    InputError
        A dimension used with two lengths, or a dtype NetCDF-3 cannot hold (complex, object).
    """
    from scipy.io import netcdf_file

    empty = {
        name: {"dims": list(v.dims), "shape": list(v.data.shape), "dtype": v.data.dtype.str}
        for name, v in ds.variables.items()
        if v.data.size == 0
    }
    stored = {name: _file_variable(name, v) for name, v in ds.variables.items() if name not in empty}
    sizes: dict[str, int] = {}
    for name, (data, dims, _) in stored.items():
        if len(dims) != data.ndim:
            raise InputError(name, data, f"has {data.ndim} axes but dimensions {dims}", "name every axis")
        for dim, size in zip(dims, data.shape, strict=True):
            if sizes.setdefault(dim, size) != size:
                raise InputError(name, data, f"gives {dim!r} length {size}, not {sizes[dim]}", "one length a name")
    attrs = dict(ds.attrs)
    json_names = sorted(k for k, v in attrs.items() if not _native_attr(v))
    attrs.update({k: dumps(attrs[k], k) for k in json_names})
    attrs.update(seqpred_json=dumps(json_names), seqpred_empty=dumps(empty))
    tmp = f"{os.fspath(path)}.tmp-{os.getpid()}"
    try:
        f = netcdf_file(tmp, "w", version=2)
        try:
            f._attributes.update({k: _attr_out(v) for k, v in attrs.items()})
            for dim, size in sizes.items():
                f.createDimension(dim, size)
            for name, (data, dims, vattrs) in stored.items():
                nc = f.createVariable(name, "c" if data.dtype.kind == "S" else data.dtype, dims)
                if data.ndim:
                    nc[:] = data
                else:
                    nc.assignValue(data)
                nc._attributes.update(vattrs)
        finally:
            f.close()
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def read_netcdf(path: str | os.PathLike[str]) -> Dataset:
    """Read a file written by :func:`write_netcdf` back into a :class:`Dataset`.

    Raises
    ------
    InputError
        The file is missing or is not a NetCDF-3 file.
    """
    from scipy.io import netcdf_file

    if not os.path.isfile(path):
        raise InputError("path", os.fspath(path), "must be an existing file", "pass the path a result was saved to")
    try:
        f = netcdf_file(path, "r", mmap=False)
    except (TypeError, ValueError, OSError) as exc:
        raise InputError("path", os.fspath(path), f"is not a NetCDF-3 file ({exc})", "pass a saved result") from None
    try:
        attrs = {k: _attr_in(v) for k, v in f._attributes.items()}
        variables = {}
        for name, nc in f.variables.items():
            vattrs = {k: _attr_in(v) for k, v in nc._attributes.items()}
            data = np.array(nc.data)
            dims = tuple(nc.dimensions)
            if data.dtype.kind == "S":
                data, dims = _strings(data), dims[:-1]
            else:
                data = data.astype(data.dtype.newbyteorder("="))
            if vattrs.get("dtype") == "bool":
                data = data.astype(bool)
            if "seqpred_dtype" in vattrs:
                data = data.astype(np.dtype(vattrs["seqpred_dtype"]))
            none_at = tuple(loads(vattrs["seqpred_none"])) if "seqpred_none" in vattrs else ()
            variables[name] = Variable(dims, data, none_at, vattrs.get("seqpred_json") == "true")
    finally:
        f.close()
    for name in loads(attrs.pop("seqpred_json", "[]")):
        attrs[name] = loads(attrs[name], name)
    for name, spec in loads(attrs.pop("seqpred_empty", "{}")).items():
        variables[name] = Variable(tuple(spec["dims"]), np.empty(spec["shape"], dtype=np.dtype(spec["dtype"])))
    return Dataset(variables, attrs)


# ------------------------------------------------------------------------------ dataclasses <-> datasets
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _dataclass_in(hint: Any) -> type | None:
    """The dataclass a field's type names (``DDEResult``, ``Check | None``), if any."""
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return hint
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        found = [a for a in typing.get_args(hint) if isinstance(a, type) and dataclasses.is_dataclass(a)]
        return found[0] if len(found) == 1 else None
    return None


def _enum_in(hint: Any) -> type[enum.Enum] | None:
    """The enum a field's type names (``Status``, ``Status | None``), if any."""
    options = typing.get_args(hint) if typing.get_origin(hint) in (typing.Union, types.UnionType) else (hint,)
    found = [a for a in options if isinstance(a, type) and issubclass(a, enum.Enum)]
    return found[0] if len(found) == 1 else None


def _records_in(hint: Any) -> type | None:
    """The record class of a ``tuple[Record, ...]`` field, if that is its type."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) is tuple and len(args) == 2 and args[1] is Ellipsis:
        return _dataclass_in(args[0])
    return None


def _is_tuple(hint: Any) -> bool:
    """Whether a field's type is a tuple (lists in JSON read back as tuples there)."""
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return any(_is_tuple(a) for a in typing.get_args(hint))
    return hint is tuple or typing.get_origin(hint) is tuple


def _column(values: list[Any], dim: str, where: str) -> Variable:
    """A table column: bool, int, optional float, str, or JSON text per entry."""
    kinds = {type(v) for v in values}
    if values and kinds <= {bool, np.bool_}:
        return Variable((dim,), np.array(values, dtype=bool))
    if values and kinds <= {int, np.int64, np.int32} and all(_INT32.min <= v <= _INT32.max for v in values):
        return Variable((dim,), np.array(values, dtype=np.int64))
    if values and kinds <= {float, np.float64, type(None)}:
        none_at = tuple(i for i, v in enumerate(values) if v is None)
        return Variable((dim,), np.array([np.nan if v is None else v for v in values], dtype=float), none_at)
    if kinds <= {str}:
        return Variable((dim,), np.array(values, dtype=str))
    return Variable((dim,), np.array([dumps(v, f"{where}[{i}]") for i, v in enumerate(values)], dtype=str), json=True)


def _uncolumn(var: Variable, where: str) -> list[Any]:
    if var.json:
        return [loads(str(s), f"{where}[{i}]") for i, s in enumerate(var.data)]
    values: list[Any] = var.data.tolist()
    for i in var.none_at:
        values[i] = None
    return values


def _dims(layout: Layout, name: str, value: np.ndarray) -> tuple[str, ...]:
    return layout.dims.get(name, tuple(f"{name}_{i}" for i in range(value.ndim)))


def encode(obj: Any, layout: Layout) -> Dataset:
    """The :class:`Dataset` of a result (module docstring for the rules)."""
    arrays: dict[str, np.ndarray] = {}
    columns: dict[str, Variable] = {}
    attrs: dict[str, Any] = {"seqpred_type": type(obj).__qualname__, "seqpred_format": FORMAT}
    attrs["source"] = f"seqpred_verify {__version__}"

    def put(prefix: str, owner: Any) -> None:
        hints = _hints(type(owner))
        for f in dataclasses.fields(owner):
            name, v = f"{prefix}{f.name}", getattr(owner, f.name)
            records = _records_in(hints[f.name])
            if name in layout.external:
                attrs[name] = None if v is None else _description(v)
            elif isinstance(v, np.ndarray):
                arrays[name] = v
            elif dataclasses.is_dataclass(v) and not isinstance(v, type):
                put(f"{name}.", v)
            elif records is not None and isinstance(v, tuple):
                for rf in dataclasses.fields(records):
                    columns[f"{name}.{rf.name}"] = _column([getattr(r, rf.name) for r in v], name, name)
            elif isinstance(v, enum.Enum) and isinstance(v.value, (int, str)) and _enum_in(hints[f.name]):
                attrs[name] = v.value  # a status code reads as its number; the field's type restores the member
            else:
                attrs[name] = v

    put("", obj)
    variables = {k: Variable(_dims(layout, k, v), v) for k, v in arrays.items() if k not in layout.derived}
    variables.update(columns)
    stored = {k: v.data for k, v in variables.items()}
    derived = []
    for name, value in ((k, v) for k, v in arrays.items() if k in layout.derived):
        try:
            rebuilt = layout.derived[name](stored)
            same = (rebuilt.shape, rebuilt.dtype) == (value.shape, value.dtype) and np.array_equal(
                rebuilt, value, equal_nan=value.dtype.kind in "fc"
            )
        except (KeyError, ValueError, IndexError):
            same = False
        if same:
            derived.append(name)
        else:
            variables[name] = Variable(_dims(layout, name, value), value)
    attrs["seqpred_derived"] = derived
    for dim, values in (layout.coords(obj) if layout.coords else {}).items():
        variables.setdefault(dim, Variable((dim,), np.asarray(values)))
    return Dataset(variables, attrs)


def decode(cls: type, ds: Dataset, layout: Layout, overrides: Mapping[str, Any] | None = None) -> Any:
    """The instance of ``cls`` that :func:`encode` turned into ``ds``.

    ``overrides`` gives values for dotted field names that the file cannot hold (a design factory).
    """
    kind = ds.attrs.get("seqpred_type")
    if kind != cls.__qualname__:
        raise InputError("path", kind, f"must hold a {cls.__qualname__} (it holds a {kind})", f"use {kind}.load")
    if int(ds.attrs.get("seqpred_format", 0)) > FORMAT:
        raise InputError("path", ds.attrs.get("source"), "was written in a later file format", "upgrade the package")
    stored = {k: v.data for k, v in ds.variables.items()}
    overrides = dict(overrides or {})
    derived = set(ds.attrs.get("seqpred_derived", ()))

    def value(name: str, hint: Any, default: Any) -> Any:
        if name in layout.external:
            keyword = next((k for k, v in layout.given.items() if v == name), name)
            return _external(name, ds.attrs.get(name), overrides.pop(name, None), default, layout, keyword)
        if name in ds.variables:
            return _readonly(stored[name])
        if name in derived:
            return _readonly(layout.derived[name](stored))
        if name in ds.attrs:
            attr = ds.attrs[name]
            if isinstance(attr, list) and _is_tuple(hint):
                attr = tuple(attr)
            members = _enum_in(hint)
            if members is not None and not isinstance(attr, enum.Enum) and attr is not None:
                attr = members(attr)
            return _function(name, attr, overrides.pop(name, None))
        nested, records = _dataclass_in(hint), _records_in(hint)
        if records is not None:
            columns = {
                rf.name: _uncolumn(ds.variables[f"{name}.{rf.name}"], f"{name}.{rf.name}")
                for rf in dataclasses.fields(records)
                if f"{name}.{rf.name}" in ds.variables
            }
            count = len(next(iter(columns.values()))) if columns else 0
            return tuple(records(**{k: col[i] for k, col in columns.items()}) for i in range(count))
        if nested is not None:
            return build(nested, f"{name}.")
        if default is not dataclasses.MISSING:
            return default
        raise InputError("path", name, "is a field the file does not hold", "save the result with this version")

    def build(klass: type, prefix: str) -> Any:
        hints = _hints(klass)
        kwargs = {}
        for f in dataclasses.fields(klass):
            default = f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
            kwargs[f.name] = value(f"{prefix}{f.name}", hints[f.name], default)
        return klass(**kwargs)

    out = build(cls, "")
    if overrides:
        raise InputError(next(iter(overrides)), overrides, "names no field of the file", "pass only what load lists")
    return out


def _description(obj: Any) -> dict[str, Any]:
    """The plain fields of a dataclass (strings, numbers, tuples of them), or a function's name: what a file
    keeps of an object it cannot hold."""
    if not dataclasses.is_dataclass(obj):
        return {"function": f"{getattr(obj, '__module__', '?')}:{getattr(obj, '__qualname__', '?')}"}
    plain = (str, int, float, bool, type(None))
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, plain) or (isinstance(v, (tuple, list)) and all(isinstance(x, plain) for x in v)):
            out[f.name] = tuple(v) if isinstance(v, list) else v
    return out


def _external(name: str, stored: Any, given: Any, default: Any, layout: Layout, keyword: str) -> Any:
    """An object the file only describes: the one passed to ``load`` if it fits the description, else the one
    the layout rebuilds, else the field's default."""
    if given is None:
        rebuilt = layout.rebuild[name](stored or {}) if name in layout.rebuild else None
        if rebuilt is not None:
            return rebuilt
        if default is dataclasses.MISSING:
            raise InputError(
                name,
                stored,
                "is an object with functions, which a file describes but cannot hold",
                f"pass it to load ({keyword}=...)",
            )
        return default
    described = _description(given)
    differ = sorted(k for k, v in (stored or {}).items() if k in described and described[k] != _tuple_or(v))
    if differ:
        raise InputError(
            name, given, f"differs from the file's {name} in {', '.join(differ)}", f"pass the {name} that was saved"
        )
    return given


def _tuple_or(value: Any) -> Any:
    """Lists read from JSON compare with tuples."""
    return tuple(value) if isinstance(value, list) else value


def _function(name: str, stored: Any, given: Any) -> Any:
    """A stored attribute, or for a function the file only names, the one passed to ``load`` in its place."""
    if not isinstance(stored, CallableRef):
        if given is not None and given != stored:
            raise InputError(name, given, f"differs from the file's {stored!r}", f"omit {name.split('.')[-1]}")
        return stored
    if given is None:
        raise InputError(
            name,
            stored.ref,
            "is a function, which a file names but cannot hold",
            f"pass that function to load ({name.split('.')[-1]}=...)",
        )
    ref = f"{getattr(given, '__module__', '?')}:{getattr(given, '__qualname__', '?')}"
    if ref != stored.ref:
        raise InputError(name, ref, f"must be the function the file names, {stored.ref}", "pass that function")
    return given


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


# ----------------------------------------------------------------------------------------- xarray, pandas
def _optional(module: str) -> Any:
    try:
        return importlib.import_module(module)
    except ImportError:
        raise ImportError(
            f"{module} is needed for this conversion and is not installed. Fix: pip install 'seqpred-verify[io]'"
        ) from None


def _table_values(var: Variable) -> np.ndarray:
    if var.json:
        return np.array(var.data, dtype=object)
    return var.data


def to_xarray(ds: Dataset) -> Any:
    """The :class:`xarray.Dataset` of ``ds`` (dimension coordinates from the variables named after them)."""
    xr = _optional("xarray")
    attrs = {k: (v if _native_attr(v) else dumps(v, k)) for k, v in ds.attrs.items()}
    return xr.Dataset({k: (v.dims, _table_values(v)) for k, v in ds.variables.items()}, attrs=attrs)


def _labels(ds: Dataset, dim: str, size: int) -> np.ndarray:
    """Coordinate values of ``dim`` (its variable), else ``1..size``."""
    return ds.variables[dim].data if dim in ds.variables else np.arange(1, size + 1)


def to_pandas(ds: Dataset, index: tuple[str, ...]) -> Any:
    """A :class:`pandas.DataFrame` of the variables whose leading dimensions are ``index``.

    Rows are the index dimensions (a MultiIndex from their coordinates when there are several); a
    variable's further axes become columns ``name_<coordinate>_...`` (``x_1``, ``z_2_1``); the columns of a
    table (a tuple of records on dimension ``records``) drop the prefix ``records.``.
    """
    pd = _optional("pandas")
    k = len(index)
    columns: dict[str, np.ndarray] = {}
    shape: tuple[int, ...] | None = None
    for name, var in ds.variables.items():
        if var.dims[:k] != index or name in index:
            continue
        values = _table_values(var)
        shape = values.shape[:k]
        label = name.removeprefix(f"{index[0]}.") if k == 1 else name
        rest = values.shape[k:]
        flat = values.reshape(int(np.prod(shape)), int(np.prod(rest)))
        labels = [_labels(ds, d, n) for d, n in zip(var.dims[k:], rest, strict=True)]
        for j, combo in enumerate(np.ndindex(*rest)):
            columns["_".join([label] + [str(labels[a][i]) for a, i in enumerate(combo)])] = flat[:, j]
    if shape is None:
        raise InputError("index", index, "names dimensions no variable starts with", "fix the result's layout")
    levels = [_labels(ds, d, n) if d in ds.variables else np.arange(n) for d, n in zip(index, shape, strict=True)]
    rows = pd.MultiIndex.from_product(levels, names=list(index)) if k > 1 else pd.Index(levels[0], name=index[0])
    return pd.DataFrame(columns, index=rows)


class DatasetIO:
    """Save, load and convert a result dataclass (mixin; the class sets ``_layout``).

    The file is NetCDF-3 (module docstring of :mod:`seqpred_verify._dataset`): it opens in MATLAB
    (``ncread``), xarray, netCDF4, Julia and R without this package.
    """

    _layout: ClassVar[Layout]

    def save(self, path: str | os.PathLike[str]) -> None:
        """Write this result to the NetCDF file ``path`` (replaced atomically); :meth:`load` reads it back.

        Parameters
        ----------
        path : str or os.PathLike
            Conventionally ending in ``.nc``.
        """
        write_netcdf(path, encode(self, self._layout))

    @classmethod
    def load(cls, path: str | os.PathLike[str], **given: Any) -> Self:
        """Read a result written by :meth:`save`: every field equal to the saved one.

        Parameters
        ----------
        path : str or os.PathLike
        **given
            What a file names or describes but cannot hold, for the fields the class lists: a closed loop's
            ``system`` (else ``None``), a sweep's design factory ``design``; each is checked against the file.

        Raises
        ------
        InputError
            The file is missing, not NetCDF, holds another type of result, or ``given`` does not fit it.
        """
        unknown = sorted(set(given) - set(cls._layout.given))
        if unknown:
            raise InputError(unknown[0], given[unknown[0]], f"is not a keyword of {cls.__name__}.load", "drop it")
        overrides = {cls._layout.given[k]: v for k, v in given.items() if v is not None}
        return typing.cast(Self, decode(cls, read_netcdf(path), cls._layout, overrides))

    def to_xarray(self) -> Any:
        """This result as an :class:`xarray.Dataset` (the variables and attributes :meth:`save` writes).

        Needs xarray (``pip install 'seqpred-verify[io]'``).
        """
        return to_xarray(encode(self, self._layout))

    def to_pandas(self) -> Any:
        """This result as a :class:`pandas.DataFrame`, one row per entry of the layout's index dimensions.

        Needs pandas (``pip install 'seqpred-verify[io]'``).
        """
        return to_pandas(encode(self, self._layout), self._layout.index)
