"""Reading the pickled parts of model and buffer files without running code from them.

``safe_loads`` unpickles with a restricted pure-Python unpickler (only the names of ``ALLOWED``, state set only on
instances of the classes of ``buildable``); ``model_custom_objects`` gives SB3's ``load`` every pickled entry of a
model zip so read, so that SB3 unpickles nothing itself. What it refuses, and why: docs/guides/files.md.
"""

from __future__ import annotations

import base64
import collections
import functools
import io
import itertools
import json
import math
import pickle
import zipfile
from collections.abc import Collection, Mapping
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from sb3_wildfire.common.compat import resolve_moved

__all__ = ["ALLOWED", "UnsafePickleError", "buildable", "model_custom_objects", "safe_loads"]


class UnsafePickleError(ValueError):
    """A pickle names or builds something outside what :func:`safe_loads` allows: loading it could run code."""


#: NumPy dtype kinds an array in a file may have: booleans, integers, floats, complex numbers, strings.
_PLAIN_KINDS = frozenset("biufcSU")


def _plain_dtype(dtype: np.dtype) -> np.dtype:
    if not isinstance(dtype, np.dtype) or dtype.hasobject or dtype.kind not in _PLAIN_KINDS or dtype.fields:
        raise UnsafePickleError(f"it builds an array of dtype {dtype!r}; only plain numeric and string dtypes are loaded")
    return dtype


def _dtype(spec: Any, align: bool = False, copy: bool = False) -> np.dtype:
    """``numpy.dtype`` for the plain kinds only."""
    if not isinstance(spec, str):
        raise UnsafePickleError(f"it builds a dtype from {type(spec).__name__} {spec!r}; only a type code is loaded")
    return _plain_dtype(np.dtype(spec, align=bool(align), copy=bool(copy)))


def _check_array_parts(data: Any, dtype: Any, shape: Any, order: Any) -> tuple[int, ...]:
    """Check an array's pickled parts: plain dtype, bytes, a shape of ints whose size is exactly the bytes'."""
    _plain_dtype(dtype)
    if not isinstance(data, (bytes, bytearray)):  # bytes(n) of an int n would allocate n bytes
        raise UnsafePickleError(f"it builds an array from a {type(data).__name__}, not from bytes")
    if not isinstance(shape, (tuple, list)) or not all(type(n) is int and n >= 0 for n in shape) or len(shape) > 32:
        raise UnsafePickleError(f"it builds an array of shape {shape!r}")
    if len(data) != math.prod(shape) * dtype.itemsize or order not in ("C", "F"):
        raise UnsafePickleError("it builds an array whose bytes do not match its shape")
    return tuple(shape)


def _frombuffer(buffer: Any, dtype: np.dtype, shape: tuple[int, ...], order: str, axis_order: Any = None) -> np.ndarray:
    """NumPy's array unpickling helper, for plain dtypes and a buffer of exactly the array's size.

    Protocol 5 pickles an array that is neither C- nor F-contiguous (a transposed one) as its bytes in memory
    order, ``order="K"`` and the permutation of its axes (``axis_order``), which must then be one.
    """
    shape = _check_array_parts(buffer, dtype, shape, "C" if order == "K" else order)
    array = np.frombuffer(bytes(buffer), dtype=dtype)
    if order == "K":
        axes = list(axis_order) if isinstance(axis_order, (tuple, list)) else None
        if axes is None or not all(type(axis) is int for axis in axes) or sorted(axes) != list(range(len(shape))):
            raise UnsafePickleError(f"it builds an array of memory order 'K' with the axis order {axis_order!r}")
        return array.reshape(shape, order="C").transpose(axes).copy(order="K")
    return array.reshape(shape, order="F" if order == "F" else "C").copy(order="A")


def _scalar(dtype: np.dtype, data: Any = None) -> Any:
    """NumPy's scalar unpickling helper, for plain dtypes and bytes of exactly the item size."""
    _plain_dtype(dtype)
    if not isinstance(data, bytes) or len(data) != dtype.itemsize:
        raise UnsafePickleError("it builds a NumPy scalar whose bytes do not match its dtype")
    return np.frombuffer(data, dtype=dtype)[0]


def _latin1(text: Any, encoding: Any = "latin1") -> bytes:
    """``_codecs.encode`` as protocol 2 pickles bytes: a str in latin-1, nothing else."""
    if not isinstance(text, str) or encoding != "latin1":
        raise UnsafePickleError("it calls _codecs.encode with other than a str in latin-1")
    return text.encode("latin1")


class _ArrayClass:
    """What ``numpy.ndarray`` resolves to: a name for :func:`_reconstruct` only, never a constructor."""

    def __new__(cls, *args: Any, **kwargs: Any) -> Any:
        raise UnsafePickleError("it calls numpy.ndarray directly (an array over raw memory)")


def _reconstruct(subtype: Any, shape: Any, dtype: Any) -> np.ndarray:
    """NumPy's older array unpickling helper (protocols below 5): an empty array whose state BUILD sets."""
    if subtype is not _ArrayClass:
        raise UnsafePickleError(f"it builds an array of the subclass {getattr(subtype, '__name__', subtype)!r}")
    return np.ndarray((0,), dtype=np.uint8)


def _build_array(array: np.ndarray, state: Any) -> None:
    """Set an array's pickled state ``(version, shape, dtype, fortran, data)`` in place, after checking every part.

    In place, so that every reference to the array (a memo entry the pickle reads again) is the finished one.
    """
    if not (isinstance(state, tuple) and len(state) == 5):
        raise UnsafePickleError("it gives an array a state that is not (version, shape, dtype, fortran, data)")
    _, shape, dtype, fortran, data = state
    if not isinstance(data, bytes):
        raise UnsafePickleError("it gives an array data that are not bytes")
    shape = _check_array_parts(data, dtype, shape, "F" if fortran else "C")
    array.__setstate__((1, shape, dtype, bool(fortran), data))  # type: ignore[arg-type]  # NumPy takes an int flag


#: Every ``(module, name)`` a model or buffer pickle may name (NumPy's array and dtype constructors are
#: replaced by the checking wrappers above).
ALLOWED: dict[str, set[str]] = {
    "numpy": {"dtype", "ndarray"},
    "numpy.core.multiarray": {"scalar", "_reconstruct"},
    "numpy._core.multiarray": {"scalar", "_reconstruct"},
    "numpy.core.numeric": {"_frombuffer"},
    "numpy._core.numeric": {"_frombuffer"},
    "numpy.random._pickle": {"__generator_ctor", "__bit_generator_ctor"},
    "numpy.random.bit_generator": {"__pyx_unpickle_SeedSequence", "SeedSequence"},
    "numpy.random._pcg64": {"PCG64", "PCG64DXSM"},
    "numpy.random._mt19937": {"MT19937"},
    "collections": {"deque"},
    "_codecs": {"encode"},
    "torch": {"device"},
    "torch.nn.modules.activation": {"ReLU", "Tanh", "LeakyReLU", "ELU", "GELU", "SiLU", "Sigmoid", "Softplus"},
    "torch.optim.adam": {"Adam"},
    "torch.optim.rmsprop": {"RMSprop"},
    "gymnasium.spaces.box": {"Box"},
    "gymnasium.spaces.discrete": {"Discrete"},
    "gymnasium.spaces.dict": {"Dict"},
    "gymnasium.spaces.multi_discrete": {"MultiDiscrete"},
    "stable_baselines3.common.utils": {"FloatSchedule", "ConstantSchedule", "LinearSchedule"},
    "stable_baselines3.common.type_aliases": {"TrainFreq", "TrainFrequencyUnit"},
    "stable_baselines3.common.buffers": {"ReplayBuffer", "RolloutBuffer", "DictReplayBuffer", "DictRolloutBuffer"},
    "stable_baselines3.common.torch_layers": {"FlattenExtractor", "CombinedExtractor"},
    "sb3_wildfire.algos.torch_layers": {"ScaledObservation", "MapExtractor"},
}
# a file naming an old module path (sb3_wildfire.policies in models of version 0.1, sb3_wildfire.algos.torch_layers
# in those of 0.2) is read as naming the path it moved to (sb3_wildfire.common.compat.MOVED_MODULES)
# the algorithms' own classes (their policies, the guided algorithms' buffer) come from the algorithm registry
# (sb3_wildfire.algos.pickled_classes), given to safe_loads and model_custom_objects as `extra_allowed`
_WRAPPERS: dict[str, Any] = {
    "dtype": _dtype,
    "ndarray": _ArrayClass,
    "_frombuffer": _frombuffer,
    "scalar": _scalar,
    "_reconstruct": _reconstruct,
}
_CODECS: dict[str, Any] = {"encode": _latin1}


@functools.cache
def buildable() -> tuple[type, ...]:
    """Return the classes whose instances a pickle may give a state to (``BUILD``), imported on first use."""
    from gymnasium import spaces
    from stable_baselines3.common import buffers, utils

    return (
        spaces.Box,
        spaces.Discrete,
        spaces.MultiDiscrete,
        spaces.Dict,
        utils.FloatSchedule,
        utils.ConstantSchedule,
        utils.LinearSchedule,
        buffers.ReplayBuffer,
        buffers.RolloutBuffer,
        np.random.Generator,
        np.random.BitGenerator,
        np.random.SeedSequence,
    )


#: The pure-Python unpickler of the standard library: unlike the C one, its BUILD can be restricted.
_PurePythonUnpickler: Any = getattr(pickle, "_Unpickler")  # noqa: B009 (private, and not in typeshed)
_BASE = _PurePythonUnpickler.dispatch

#: The deepest nesting of containers (tuples, lists, dicts, sets, objects) a pickle may build: SB3's
#: files nest three or four levels.
MAX_DEPTH = 32
#: The most items a pickled object may hold, an item reached twice counted twice: what hashing, comparing
#: or printing it visits (64 tuples each holding the one before twice are 2**64 items in 460 bytes).
MAX_ITEMS = 1_000_000
#: The most objects the checks of one pickle visit in all (a bound on the work of unpickling it).
MAX_WORK = 10_000_000
#: The names a pickle may call (``REDUCE``, ``INST``, ``OBJ``) rather than only name or ``NEWOBJ``: the
#: helpers NumPy, the standard library and torch pickle their objects with. Calling a space's or a
#: buffer's constructor with the file's arguments would allocate what the file asks.
_CALLABLE = frozenset(
    {
        "dtype", "ndarray", "scalar", "_reconstruct", "_frombuffer", "__generator_ctor", "__bit_generator_ctor",
        "__pyx_unpickle_SeedSequence", "PCG64", "PCG64DXSM", "MT19937", "deque", "encode", "device", "TrainFrequencyUnit",
    }
)  # fmt: skip


def _children(value: Any) -> Any:
    """Return what ``value`` holds for the nesting checks (``None`` for a leaf: a number, str, array, class, ...)."""
    if isinstance(value, (tuple, list, set, frozenset, collections.deque)):
        return value
    if isinstance(value, dict):
        return itertools.chain(value.keys(), value.values())
    if isinstance(value, type) or isinstance(value, np.ndarray):
        return None
    state = getattr(value, "__dict__", None)
    return state.values() if isinstance(state, dict) else None


class _RestrictedUnpickler(_PurePythonUnpickler):
    dispatch: ClassVar[dict[int, Any]] = dict(_BASE)

    def __init__(self, file: Any, extra_allowed: Mapping[str, Collection[str]] | None = None) -> None:
        super().__init__(file)
        self._extra_allowed = extra_allowed or {}
        self._work = 0
        # (height, items) of the tuples and frozensets checked so far, which cannot change, kept alive
        # so that their ids stay theirs
        self._extents: dict[int, tuple[int, int, Any]] = {}

    def find_class(self, module: str, name: str) -> Any:
        module, name = resolve_moved(module, name)
        if name not in ALLOWED.get(module, ()) and name not in self._extra_allowed.get(module, ()):
            raise UnsafePickleError(f"it names {module}.{name}, which sb3-wildfire does not load from files")
        if name in _WRAPPERS and module.startswith("numpy"):
            return _WRAPPERS[name]
        if module == "_codecs":
            return _CODECS[name]
        return super().find_class(module, name)

    def check_extent(self, value: Any) -> None:
        """Refuse ``value`` if it nests deeper than :data:`MAX_DEPTH` or holds more than :data:`MAX_ITEMS` items.

        Checked before anything hashes, compares or calls with a value of the pickle, and on the result.
        """
        seen: dict[int, tuple[int, int]] = {}
        in_progress: set[int] = set()

        def extent(item: Any, depth: int) -> tuple[int, int, bool]:
            """Return (height, items, whether it can never change) of ``item``."""
            children = _children(item)
            if children is None:
                return 0, 1, True
            key = id(item)
            known = self._extents.get(key)
            if known is not None and known[2] is item:
                height, items = known[0], known[1]
            elif key in seen:
                (height, items), fixed = seen[key], False
                if key in in_progress:
                    return 0, 1, False  # an object holding itself (only mutable ones can): counted once
            else:
                self._work += 1
                if self._work > MAX_WORK:
                    raise UnsafePickleError(f"it takes more than {MAX_WORK} steps to check: too much work to unpickle")
                if depth >= MAX_DEPTH:
                    raise UnsafePickleError(f"it nests objects more than {MAX_DEPTH} deep")
                in_progress.add(key)
                seen[key] = (0, 1)
                height, items, fixed = 0, 1, isinstance(item, (tuple, frozenset))
                for child in children:
                    child_height, child_items, child_fixed = extent(child, depth + 1)
                    height, items, fixed = max(height, child_height + 1), items + child_items, fixed and child_fixed
                    if items > MAX_ITEMS:
                        raise UnsafePickleError(f"it holds more than {MAX_ITEMS} items (counting repeated references)")
                in_progress.discard(key)
                seen[key] = (height, items)
                if fixed:
                    self._extents[key] = (height, items, item)
                return height, items, fixed
            if depth + height > MAX_DEPTH:
                raise UnsafePickleError(f"it nests objects more than {MAX_DEPTH} deep")
            return height, items, known is not None and known[2] is item

        extent(value, 0)

    def _checked(self, *values: Any) -> None:
        for value in values:
            self.check_extent(value)

    def _check_callable(self, function: Any) -> None:
        wrapper = any(function is helper for helper in (*_WRAPPERS.values(), *_CODECS.values()))
        if not wrapper and getattr(function, "__name__", None) not in _CALLABLE:
            name = getattr(function, "__qualname__", type(function).__name__)
            raise UnsafePickleError(f"it calls {name} with arguments of its own, which sb3-wildfire does not allow")

    def load_reduce(self) -> None:
        self._check_callable(self.stack[-2])
        self._checked(self.stack[-1])
        _BASE[pickle.REDUCE[0]](self)

    def load_newobj(self) -> None:
        self._checked(self.stack[-1])
        _BASE[pickle.NEWOBJ[0]](self)

    def load_newobj_ex(self) -> None:
        self._checked(self.stack[-1], self.stack[-2])
        _BASE[pickle.NEWOBJ_EX[0]](self)

    def load_inst(self) -> None:
        raise UnsafePickleError("it uses the INST opcode, which the files SB3 writes never do")

    def load_obj(self) -> None:
        raise UnsafePickleError("it uses the OBJ opcode, which the files SB3 writes never do")

    def load_setitem(self) -> None:  # the key is hashed
        self._checked(self.stack[-2])
        _BASE[pickle.SETITEM[0]](self)

    def load_setitems(self) -> None:  # the items since the mark, every other one a key
        self._checked(*self.stack[::2])
        _BASE[pickle.SETITEMS[0]](self)

    def load_dict(self) -> None:
        self._checked(*self.stack[::2])
        _BASE[pickle.DICT[0]](self)

    def load_additems(self) -> None:
        self._checked(*self.stack)
        _BASE[pickle.ADDITEMS[0]](self)

    def load_frozenset(self) -> None:
        self._checked(*self.stack)
        _BASE[pickle.FROZENSET[0]](self)

    def load_build(self) -> None:
        state = self.stack[-1]
        target = self.stack[-2]
        self._checked(state)
        if isinstance(target, type):
            raise UnsafePickleError(f"it sets attributes of the class {target.__name__}, which would change it for every user")
        if isinstance(target, np.ndarray):  # an array of the older protocols: its state set from checked parts
            self.stack.pop()
            _build_array(target, state)
            return
        if isinstance(target, np.dtype):
            canonical = target.__reduce__()[2]
            if state != canonical:
                raise UnsafePickleError(f"it gives the dtype {target!r} a state of its own")
            self.stack.pop()  # the dtype is already exactly what the state says
            return
        if not isinstance(target, buildable()):
            raise UnsafePickleError(f"it sets the state of a {type(target).__name__}, which sb3-wildfire does not load")
        if isinstance(state, tuple) and not hasattr(target, "__setstate__"):
            raise UnsafePickleError(f"it sets slot attributes of a {type(target).__name__}")
        _BASE[pickle.BUILD[0]](self)

    for _opcode, _method in (
        (pickle.REDUCE, load_reduce),
        (pickle.NEWOBJ, load_newobj),
        (pickle.NEWOBJ_EX, load_newobj_ex),
        (pickle.INST, load_inst),
        (pickle.OBJ, load_obj),
        (pickle.SETITEM, load_setitem),
        (pickle.SETITEMS, load_setitems),
        (pickle.DICT, load_dict),
        (pickle.ADDITEMS, load_additems),
        (pickle.FROZENSET, load_frozenset),
        (pickle.BUILD, load_build),
    ):
        dispatch[_opcode[0]] = _method
    del _opcode, _method


def safe_loads(data: bytes, extra_allowed: Mapping[str, Collection[str]] | None = None) -> Any:
    """Unpickle ``data`` within :data:`ALLOWED` and :func:`buildable`; anything else raises :class:`UnsafePickleError`.

    ``extra_allowed`` (``{module: names}``) adds classes that may be named, not built: the algorithms' policy
    classes, which model files pickle by reference.

    Nesting deeper than :data:`MAX_DEPTH`, more than :data:`MAX_ITEMS` items in one object (counting
    repeated references) or more than :data:`MAX_WORK` steps of checking are refused too, before
    anything hashes or calls with such a value.
    """
    unpickler = _RestrictedUnpickler(io.BytesIO(data), extra_allowed)
    try:
        result = unpickler.load()
        unpickler.check_extent(result)
        return result
    except UnsafePickleError:
        raise
    except RecursionError:
        raise UnsafePickleError("it nests objects too deeply") from None


def model_custom_objects(
    path: str | Path, extra_allowed: Mapping[str, Collection[str]] | None = None, skipped: Collection[str] = ()
) -> dict[str, Any]:
    """Return every pickled entry of the SB3 model zip at ``path``, unpickled by :func:`safe_loads`.

    Passed as ``custom_objects`` to SB3's ``load``, these replace the pickled entries, so SB3 unpickles
    nothing. An entry naming or building anything outside what :func:`safe_loads` allows raises
    :class:`UnsafePickleError` naming the entry. The ``skipped`` entries are not read: they come back as
    ``None`` (entries the algorithm's ``load`` rebuilds).
    """
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data"))
    objects: dict[str, Any] = {}
    for key, value in data.items():
        if key in skipped:
            objects[key] = None
        elif isinstance(value, dict) and ":serialized:" in value:
            try:
                objects[key] = safe_loads(base64.b64decode(value[":serialized:"].encode()), extra_allowed)
            except UnsafePickleError as error:
                raise UnsafePickleError(f"its {key!r} entry cannot be loaded safely: {error}") from None
            except (
                pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, ImportError, IndexError, KeyError,
                RuntimeError, OverflowError, MemoryError, UnicodeDecodeError,
            ) as error:  # fmt: skip
                reason = str(error).splitlines()[0] if str(error) else ""
                raise UnsafePickleError(f"its {key!r} entry is damaged: {type(error).__name__}: {reason}") from None
    return objects
