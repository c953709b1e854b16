"""Reading the pickled parts of model and buffer files without running code from them.

An SB3 model zip stores some attributes (spaces, schedules, the policy class and its keyword arguments,
the last observations) as cloudpickle bytes, which ``pickle`` would turn back into objects by calling
whatever the bytes name: a crafted file can make that ``os.system``. :func:`safe_loads` unpickles with a
``find_class`` that resolves only the names in :data:`ALLOWED` (array, space, schedule and buffer types,
the policy classes of the algorithms we train, torch activations and optimizers) and refuses any other
name before anything is called. :func:`model_custom_objects` does this for every pickled entry of a model
zip, so that SB3's ``load(..., custom_objects=...)`` takes the results and unpickles nothing itself.
"""

from __future__ import annotations

import base64
import io
import json
import pickle
import zipfile
from pathlib import Path
from typing import Any

__all__ = ["ALLOWED", "UnsafePickleError", "model_custom_objects", "safe_loads"]


class UnsafePickleError(ValueError):
    """A pickle names something outside :data:`ALLOWED`: loading it could run code."""


_NUMPY = {
    "numpy": {"dtype", "ndarray"},
    "numpy.core.multiarray": {"_reconstruct", "scalar"},
    "numpy._core.multiarray": {"_reconstruct", "scalar"},
    "numpy.core.numeric": {"_frombuffer"},
    "numpy._core.numeric": {"_frombuffer"},
    "numpy.random._pickle": {"__generator_ctor", "__bit_generator_ctor", "__randomstate_ctor"},
    "numpy.random.bit_generator": {"__pyx_unpickle_SeedSequence", "SeedSequence"},
    "numpy.random._pcg64": {"PCG64", "PCG64DXSM"},
    "numpy.random._mt19937": {"MT19937"},
    "numpy.random._generator": {"Generator"},
}
_TORCH_ACTIVATIONS = {"ReLU", "Tanh", "LeakyReLU", "ELU", "GELU", "SiLU", "Sigmoid", "Softplus", "Identity"}

#: Every ``(module, name)`` a model or buffer pickle may name: plain data types, and classes of the
#: libraries we train with that are constructed from data only.
ALLOWED: dict[str, set[str]] = {
    **_NUMPY,
    "builtins": {"object", "set", "frozenset", "slice", "complex", "float", "int", "bool", "tuple", "list", "dict"},
    "copyreg": {"_reconstructor"},
    "collections": {"deque", "OrderedDict"},
    "torch": {"device", "float32", "float64", "int64"},
    "torch.nn.modules.activation": _TORCH_ACTIVATIONS,
    "torch.nn.modules.linear": {"Identity"},
    "torch.optim.adam": {"Adam"},
    "torch.optim.rmsprop": {"RMSprop"},
    "gymnasium.spaces.box": {"Box"},
    "gymnasium.spaces.discrete": {"Discrete"},
    "gymnasium.spaces.multi_discrete": {"MultiDiscrete"},
    "stable_baselines3.common.utils": {"FloatSchedule", "ConstantSchedule", "LinearSchedule"},
    "stable_baselines3.common.type_aliases": {"TrainFreq", "TrainFrequencyUnit"},
    "stable_baselines3.common.buffers": {"ReplayBuffer", "RolloutBuffer"},
    "stable_baselines3.common.torch_layers": {"FlattenExtractor"},
    "stable_baselines3.common.policies": {"ActorCriticPolicy"},
    "stable_baselines3.dqn.policies": {"DQNPolicy"},
    "sb3_contrib.qrdqn.policies": {"QRDQNPolicy"},
    "sb3_wildfire.torch_layers": {"ScaledObservation"},
    "sb3_wildfire.policies": {"ScaledObservation"},  # the path models of version 0.1 name
}


class _RestrictedUnpickler(pickle.Unpickler):
    def find_class(self, module: str, name: str) -> Any:
        if name in ALLOWED.get(module, ()):
            return super().find_class(module, name)
        raise UnsafePickleError(f"it names {module}.{name}, which sb3-wildfire does not load from files")


def safe_loads(data: bytes) -> Any:
    """Unpickle ``data``, resolving only the names in :data:`ALLOWED`; anything else raises :class:`UnsafePickleError`."""
    return _RestrictedUnpickler(io.BytesIO(data)).load()


def model_custom_objects(path: str | Path) -> dict[str, Any]:
    """Return every pickled entry of the SB3 model zip at ``path``, unpickled by :func:`safe_loads`.

    Passed as ``custom_objects`` to SB3's ``load``, these replace the pickled entries, so SB3 unpickles
    nothing. An entry naming anything outside :data:`ALLOWED` raises :class:`UnsafePickleError` naming the
    entry and the name.
    """
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data"))
    objects: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict) and ":serialized:" in value:
            try:
                objects[key] = safe_loads(base64.b64decode(value[":serialized:"].encode()))
            except UnsafePickleError as error:
                raise UnsafePickleError(f"its {key!r} entry cannot be loaded safely: {error}") from None
            except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, ImportError) as error:
                raise UnsafePickleError(f"its {key!r} entry is damaged: {type(error).__name__}: {error}") from None
    return objects
