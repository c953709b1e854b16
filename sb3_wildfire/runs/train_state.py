"""The exact training state of a checkpoint: the envs' fires, drones, weather and generators, as plain arrays."""

from __future__ import annotations

import json
import os
import random
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_wildfire.common.files import (
    atomic_write,
    checked_npz,
)
from sb3_wildfire.envs.weather import wind_vector
from sb3_wildfire.runs.config import RunFileError

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = ["STATE_REBUILT", "STATE_RESTORED", "load_train_state", "save_train_state"]


#: What a training state restores of each env object: the state its steps change (the fires, the weather
#: drawn for them, the drones, the step counts, the last observations, the generator). Everything else an
#: object holds is built from the run's ``config.json`` (the reward table, the kernels, the lookup tables)
#: or follows from these (a drone's cell and 3x3 window from its position, the wind's vectors and heat
#: kernels from its direction), and is never read from the file.
STATE_RESTORED: dict[str, tuple[str, ...]] = {
    "WildfireSimulator": ("rng", "forest", "drones", "lengths", "observations"),
    "Forest": (
        "density", "cells", "temperature", "ignitions", "wind_direction", "moisture_base", "elevation", "_slope",
        "slope_features",
    ),
    "Drones": ("positions", "help", "nearest"),
}  # fmt: skip
#: The other attributes of each env object, which files of version 0.2 hold too: accepted, never read.
#: A file naming any attribute outside these and :data:`STATE_RESTORED` is refused.
STATE_REBUILT: dict[str, frozenset[str]] = {
    "WildfireSimulator": frozenset({"n_forests", "config"}),
    "Forest": frozenset({
        "n_forests", "config", "_density_kernel", "_max_temperature", "_left", "_right", "_band", "_ignition_box",
        "_start_fire", "_wind_vectors", "_moisture_kernel", "_terrain_kernel", "_advects", "_unsettled",
        "_centre_temperature", "_radius", "_left_b", "_right_b",
    }),
    "Drones": frozenset({
        "n_forests", "config", "n_drones", "cell", "window", "window_inside", "_move_table", "_position_table",
        "_window_inside_table", "_window_table", "_border", "_forest_offset", "_batch", "_drone",
        "_move_inside_table", "_centre", "_first_drone", "_first_pair", "_not_self", "reward_names",
        "reward_info_keys", "reward_counts", "reward_strides", "reward_table", "reward_values",
    }),
}  # fmt: skip
#: The most bytes a training state's ``meta`` (JSON: the generators' states and the layout) may declare.
_MAX_META_BYTES = 16 << 20


def _encode(value: Any, key: str, arrays: dict[str, np.ndarray]) -> Any:
    """Return ``value`` as JSON, its arrays moved to ``arrays`` under names from ``key``.

    An env object keeps its :data:`STATE_RESTORED` attributes, each under ``key.NAME``.
    """
    if isinstance(value, np.ndarray):
        arrays[key] = value
        return {"array": key}
    if isinstance(value, np.random.Generator):
        return {"generator": value.bit_generator.state}
    if isinstance(value, dict) and value and all(isinstance(item, np.ndarray) for item in value.values()):
        # the observations of a Dict observation: each key's array under ``key[name]``
        return {"arrays": {str(name): _encode(item, f"{key}[{name}]", arrays) for name, item in value.items()}}
    if value is None:
        return None
    kind = type(value).__name__
    if kind in STATE_RESTORED and type(value).__module__.startswith("sb3_wildfire.envs."):
        return {"object": {name: _encode(getattr(value, name), f"{key}.{name}", arrays) for name in STATE_RESTORED[kind]}}
    raise TypeError(f"cannot save {key} of type {kind} in a training state")


class _StateReader:
    """The checks of one training state against the live env, gathering the assignments to make once all pass.

    Nothing is assigned while reading: :meth:`apply` makes every assignment, after the whole file was checked.

    :param data: the open ``.npz``
    :param layout: the shape and dtype of each array the live env implies, by name (checked from the headers)
    """

    def __init__(self, data: Any, layout: dict[str, tuple[tuple[int, ...], np.dtype]]) -> None:
        self.data = data
        self.layout = layout
        self.steps: list[Callable[[], None]] = []
        #: arrays the file names for attributes that are rebuilt (files of version 0.2): accepted, never read
        self.unread: set[str] = set()
        self.read: set[str] = set()

    def array(self, value: Any, where: str, env: Any) -> np.ndarray:
        """Return the array ``where`` that ``value`` names, checked against the live env's."""
        if not (isinstance(value, dict) and value == {"array": where}) or where not in self.layout:
            raise ValueError(f"its `{where}` must be the array {where!r} of the env's shape, got {value!r:.80}")
        array = self.data[where]
        self.read.add(where)
        _check_state_array(where, array, env)
        return array

    def observations(self, value: Any, where: str, env: Any) -> np.ndarray | dict[str, np.ndarray]:
        """Return the observations ``value`` names: one array, or one per key of the env's ``Dict`` observation."""
        space = env.observation_space
        if not hasattr(space, "spaces"):
            return self.array(value, where, env)
        keys = value.get("arrays") if isinstance(value, dict) and set(value) == {"arrays"} else None
        if not isinstance(keys, dict) or set(keys) != set(space.spaces):
            raise ValueError(f"its `{where}` must name one array per key {sorted(space.spaces)}, got {value!r:.80}")
        return {name: self.array(keys[name], f"{where}[{name}]", env) for name in space.spaces}

    def generator(self, value: Any, target: np.random.Generator, where: str) -> dict[str, Any]:
        """Return the bit generator state ``value`` holds for ``target``, checked on a fresh generator of its kind."""
        state = value.get("generator") if isinstance(value, dict) and set(value) == {"generator"} else None
        _check_bit_generator_state(state, type(target.bit_generator), where)
        return state  # type: ignore[return-value]

    def rebuilt(self, value: Any) -> None:
        """Note the arrays an attribute that is rebuilt names (files of version 0.2), so they are not unknown."""
        if isinstance(value, dict):
            if set(value) == {"array"} and isinstance(value["array"], str):
                self.unread.add(value["array"])
            for item in value.values():
                self.rebuilt(item)
        elif isinstance(value, list):
            for item in value:
                self.rebuilt(item)

    def fields(self, value: Any, target: Any, where: str) -> dict[str, Any]:
        """Return the attributes ``value`` holds for the env object ``target``, every name checked."""
        kind = type(target).__name__
        saved = value.get("object") if isinstance(value, dict) and set(value) == {"object"} else None
        if not isinstance(saved, dict):
            raise ValueError(f"its `{where}` must describe a {kind}, got {value!r:.80}")
        unknown = sorted(set(saved) - set(STATE_RESTORED[kind]) - STATE_REBUILT[kind])
        missing = sorted(set(STATE_RESTORED[kind]) - set(saved))
        if unknown or missing:
            raise ValueError(
                f"its `{where}` ({kind}) must hold {list(STATE_RESTORED[kind])}"
                + (f"; it names the unknown {unknown[:5]}" if unknown else "")
                + (f"; it has no {missing}" if missing else "")
            )
        for name in set(saved) & STATE_REBUILT[kind]:
            self.rebuilt(saved[name])
        return saved

    def part(self, env: Any, saved: Any, prefix: str) -> None:
        """Check the state of one :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` and plan its assignments."""
        if not isinstance(saved, dict):
            raise ValueError(f"its state of the config {prefix or 'part0.'} is not a JSON object")
        returns = self.array(saved.get("returns"), f"{prefix}returns", env)
        sums = self.array(saved.get("component_sums"), f"{prefix}component_sums", env)
        sim = env.sim
        where = f"{prefix}sim"
        simulator = self.fields(saved.get("sim"), sim, where)
        rng = self.generator(simulator["rng"], sim.rng, f"{where}.rng")
        lengths = self.array(simulator["lengths"], f"{where}.lengths", env)
        observations = self.observations(simulator["observations"], f"{where}.observations", env)
        forest_fields = self.fields(simulator["forest"], sim.forest, f"{where}.forest")
        forest: dict[str, np.ndarray | None] = {}
        for name in STATE_RESTORED["Forest"]:
            value, live = forest_fields[name], getattr(sim.forest, name)
            if live is None or value is None:  # off in this config (moisture, terrain)
                if (live is None) != (value is None):
                    raise ValueError(
                        f"its `{where}.forest.{name}` is {'an array' if live is None else 'none'} where the env's is not"
                    )
                forest[name] = None
            else:
                forest[name] = self.array(value, f"{where}.forest.{name}", env)
        drone_fields = self.fields(simulator["drones"], sim.drones, f"{where}.drones")
        drones = {name: self.array(drone_fields[name], f"{where}.drones.{name}", env) for name in STATE_RESTORED["Drones"]}

        def assign() -> None:
            env._returns, env._component_sums = returns, sums
            sim.rng.bit_generator.state = rng
            sim.lengths, sim.observations = lengths, observations
            for name, array in forest.items():
                setattr(sim.forest, name, array)
            sim.forest._wind_vectors = wind_vector(sim.forest.wind_direction)  # as each step computes them
            if sim.forest._advects:
                sim.forest._set_heat_kernels(np.arange(sim.n_forests))
            sim.drones.place(drones["positions"])  # the cells and 3x3 windows follow
            sim.drones.help, sim.drones.nearest = drones["help"], drones["nearest"]

        self.steps.append(assign)

    def generators(self, model: BaseAlgorithm, meta: dict[str, Any], env: Any) -> None:
        """Check the state of the generators training draws from, of the LSTM and of the reward normalization; plan them."""
        import torch

        numpy_keys = self.array({"array": "numpy_keys"}, "numpy_keys", env)
        numpy_state = _numpy_state(meta.get("numpy"), numpy_keys)
        python_state = _python_state(meta.get("python"))
        torch_state = torch.from_numpy(self.array({"array": "torch_rng"}, "torch_rng", env).copy())
        torch.Generator().set_state(torch_state)  # refuses a state of another size
        space_state = meta.get("action_space")
        if space_state is not None:
            _check_bit_generator_state(space_state, np.random.PCG64, "action_space")
        names = [name for name in self.data.files if name.startswith(("lstm_", "reward_")) and name in self.layout]
        extra = {name: self.array({"array": name}, name, env) for name in names}
        normalizer = reward_normalizer_of(model)
        lstm = getattr(model, "_last_lstm_states", None)

        def assign() -> None:
            np.random.set_state(numpy_state)
            random.setstate(python_state)
            torch.set_rng_state(torch_state)
            if space_state is not None:
                model.action_space.seed(0)  # creates its generator, whose state is then replaced
                model.action_space.np_random.bit_generator.state = space_state
            if normalizer is not None and "reward_returns" in extra:
                normalizer.ret_rms.mean, normalizer.ret_rms.var = extra["reward_rms_mean"], extra["reward_rms_var"]
                normalizer.ret_rms.count = float(extra["reward_rms_count"])
                normalizer.returns = extra["reward_returns"]
            if lstm is not None and "lstm_pi_hidden" in extra:
                saved = [extra[f"lstm_{part}_{kind}"] for part in ("pi", "vf") for kind in ("hidden", "cell")]
                current = [lstm.pi[0], lstm.pi[1], lstm.vf[0], lstm.vf[1]]
                tensors = [torch.from_numpy(array).to(tensor.device) for array, tensor in zip(saved, current, strict=True)]
                model._last_lstm_states = type(lstm)((tensors[0], tensors[1]), (tensors[2], tensors[3]))  # type: ignore[attr-defined]

        self.steps.append(assign)

    def apply(self) -> None:
        """Make every assignment planned."""
        for step in self.steps:
            step()


def _check_state_array(where: str, array: np.ndarray, env: Any) -> None:
    """Check the values of a restored array of ``env``'s state (its shape and dtype were checked from its header)."""
    config, name = env.config, where.rsplit(".", 1)[-1]
    if array.dtype.kind == "f" and not np.all(np.isfinite(array)):
        raise ValueError(f"its `{where}` holds values that are not finite (NaN or infinite)")
    allowed = {
        "cells": (0, 2, "0, 1 or 2 (healthy, burning, burned)"),
        "density": (0.0, 1.0, "in [0, 1]"),
        "moisture_base": (0.0, 1.0, "in [0, 1]"),
        "temperature": (0.0, np.inf, ">= 0"),
        "_slope": (np.finfo(np.float64).tiny, np.inf, "> 0"),
        "ignitions": (0, config.grid_size - 1, f"cells of the grid, 0 to {config.grid_size - 1}"),
        "positions": (0, config.grid_size - 1, f"cells of the grid, 0 to {config.grid_size - 1}"),
        "nearest": (0, config.n_drones - 1, f"drones 0 to {config.n_drones - 1}"),
        "lengths": (0, config.max_cycles, f"steps 0 to max_cycles={config.max_cycles}"),
    }
    if name in allowed and array.size:
        low, high, what = allowed[name]
        if array.min() < low or array.max() > high:
            raise ValueError(f"its `{where}` holds values other than {what}: {array.min()} to {array.max()}")


def _check_bit_generator_state(state: Any, kind: type, where: str) -> None:
    """Check ``state`` is a state of the bit generator ``kind`` by setting it on a fresh one; raise ``ValueError``."""
    try:
        kind().state = state
    except (TypeError, ValueError, KeyError, OverflowError) as error:
        raise ValueError(f"its `{where}` is not a {kind.__name__} generator's state: {error}") from None


def _state_layout(env: Any, parts: list[Any], model: BaseAlgorithm) -> dict[str, tuple[tuple[int, ...], np.dtype]]:
    """Return the shape and dtype of each array a training state of ``model`` on ``env`` holds, by name."""
    import torch

    def like(value: Any) -> tuple[tuple[int, ...], np.dtype]:
        return tuple(value.shape), np.dtype(value.dtype)

    layout: dict[str, tuple[tuple[int, ...], np.dtype]] = {}
    for c, part in enumerate(parts):
        prefix = f"part{c}." if c else ""
        arrays: dict[str, np.ndarray] = {}
        _encode_part(part, prefix, arrays)
        layout.update({name: like(array) for name, array in arrays.items()})
        sim = part.sim  # a built env has observed nothing yet
        space = part.observation_space
        boxes = {f"[{name}]": box for name, box in space.spaces.items()} if hasattr(space, "spaces") else {"": space}
        for suffix, box in boxes.items():
            layout[f"{prefix}sim.observations{suffix}"] = ((sim.n_forests, part.n_drones, *box.shape), np.dtype(box.dtype))
    numpy_state: tuple[Any, ...] = np.random.get_state()  # type: ignore[assignment]
    layout["numpy_keys"] = like(np.asarray(numpy_state[1]))
    layout["torch_rng"] = like(torch.get_rng_state().numpy())
    lstm = getattr(model, "_last_lstm_states", None)
    if lstm is not None:
        for name, (hidden, cell) in zip(("pi", "vf"), (lstm.pi, lstm.vf), strict=True):
            layout[f"lstm_{name}_hidden"] = (tuple(hidden.shape), np.dtype(np.float32))
            layout[f"lstm_{name}_cell"] = (tuple(cell.shape), np.dtype(np.float32))
    normalizer = reward_normalizer_of(model)
    if normalizer is not None:
        layout["reward_rms_mean"], layout["reward_rms_var"] = like(normalizer.ret_rms.mean), like(normalizer.ret_rms.var)
        layout["reward_rms_count"] = ((), np.dtype(np.float64))
        layout["reward_returns"] = like(normalizer.returns)
    return layout


def _training_env(model: BaseAlgorithm) -> Any:
    """Return the vector env ``model`` trains on, under its wrappers (MAPPO's global state adds one)."""
    env = model.get_env()
    return None if env is None else env.unwrapped


def _env_parts(env: Any) -> list[Any] | None:
    """Return the :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` of each config of ``env`` (``None``: another env).

    A :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` is its own one part; a
    :class:`~sb3_wildfire.envs.mixed.MixedWildfireVecEnv` has one per config.
    """
    from sb3_wildfire.envs.mixed import MixedWildfireVecEnv
    from sb3_wildfire.envs.vec_env import WildfireVecEnv

    if isinstance(env, WildfireVecEnv):
        return [env]
    if isinstance(env, MixedWildfireVecEnv):
        return list(env.envs)
    return None


def _encode_part(env: Any, prefix: str, arrays: dict[str, np.ndarray]) -> dict[str, Any]:
    """Return the state of one :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` as JSON, its arrays moved to ``arrays``."""
    return {
        "sim": _encode(env.sim, f"{prefix}sim", arrays),
        "returns": _encode(env._returns, f"{prefix}returns", arrays),
        "component_sums": _encode(env._component_sums, f"{prefix}component_sums", arrays),
    }


def reward_normalizer_of(model: BaseAlgorithm) -> Any:
    """Return the ``VecNormalize`` among the wrappers of ``model``'s env (``normalize_reward``), or ``None``.

    SB3's own record of it (``get_vec_normalize_env``), kept by the model from its constructor and ``set_env``.
    """
    return model.get_vec_normalize_env()


def save_train_state(model: BaseAlgorithm, path: str | os.PathLike) -> None:
    """Write what an exact resume needs beyond the model zip, as plain arrays (``.npz``, no pickle), atomically.

    That is the state of the training env (a :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv`: its fires,
    drones, generator and episode sums, :data:`STATE_RESTORED`; a
    :class:`~sb3_wildfire.envs.mixed.MixedWildfireVecEnv`: that of each config's), of the random
    generators training draws from (torch's, NumPy's global one, Python's and the action space's), a
    recurrent policy's memory of each slot (RecurrentPPO's LSTM states) and the reward normalization's
    running statistics and discounted returns (``normalize_reward``). Nothing
    is written for another kind of env.
    """
    import torch

    env = _training_env(model)
    parts = _env_parts(env)
    if parts is None:
        return
    arrays: dict[str, Any] = {}
    np_state: tuple[Any, ...] = np.random.get_state()  # type: ignore[assignment]
    arrays["numpy_keys"] = np.asarray(np_state[1])
    arrays["torch_rng"] = torch.get_rng_state().numpy()
    space_rng = getattr(model.action_space, "_np_random", None)
    lstm = getattr(model, "_last_lstm_states", None)  # RecurrentPPO's memory of each slot, which its zip leaves out
    if lstm is not None:
        for part, (hidden, cell) in zip(("pi", "vf"), (lstm.pi, lstm.vf), strict=True):
            arrays[f"lstm_{part}_hidden"], arrays[f"lstm_{part}_cell"] = hidden.cpu().numpy(), cell.cpu().numpy()
    normalizer = reward_normalizer_of(model)
    if normalizer is not None:
        arrays["reward_rms_mean"], arrays["reward_rms_var"] = normalizer.ret_rms.mean, normalizer.ret_rms.var
        arrays["reward_rms_count"] = np.asarray(normalizer.ret_rms.count, dtype=np.float64)
        arrays["reward_returns"] = normalizer.returns
    meta = {
        "n_envs": env.num_envs,
        **_encode_part(parts[0], "", arrays),
        # a mixed env's other configs (the first one's state is above, as a plain env's)
        **(
            {"parts": [_encode_part(part, f"part{c}.", arrays) for c, part in enumerate(parts[1:], 1)]}
            if len(parts) > 1
            else {}
        ),
        "numpy": [np_state[0], *(value.item() if isinstance(value, np.generic) else value for value in np_state[2:])],
        "python": random.getstate(),
        "action_space": None if space_rng is None else space_rng.bit_generator.state,
    }
    atomic_write(path, lambda tmp: np.savez(tmp, meta=np.array(json.dumps(meta)), **arrays))


#: The keys of a training state's ``meta``.
_META_KEYS = frozenset({"n_envs", "sim", "returns", "component_sums", "parts", "numpy", "python", "action_space"})


def load_train_state(model: BaseAlgorithm, path: str | os.PathLike) -> None:
    """Restore what :func:`save_train_state` wrote into ``model``'s env and the random generators.

    The env must be a :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` (or the
    :class:`~sb3_wildfire.envs.mixed.MixedWildfireVecEnv`) of the run's settings; it needs no
    ``reset()`` afterwards (its fires go on). Only the state the steps change is restored
    (:data:`STATE_RESTORED`); what the config sets comes from the env built from the run's ``config.json``.
    The whole file is checked before anything is restored: each array's shape and dtype from its header
    against the live env's (so nothing a header declares is allocated), then its values (finite; cells 0, 1
    or 2; positions and start fires inside the grid; step counts within ``max_cycles``), every generator's
    state on a fresh generator, and every name (an attribute or an array the env does not have is refused).
    A file that fails any check raises :class:`RunFileError` naming it, and nothing is changed.
    """
    path = Path(path)
    env = _training_env(model)
    parts = _env_parts(env)
    try:
        if parts is None:
            raise ValueError(f"the model's env is {env!r}, not a wildfire vector env")
        reader = _read_train_state(model, env, parts, path)
    except (OSError, ValueError, TypeError, KeyError, AttributeError, EOFError, RuntimeError, zipfile.BadZipFile) as error:
        raise RunFileError(
            f"the training state {str(path)!r} is damaged or not this run's: {type(error).__name__}: {error}"
        ) from None
    reader.apply()
    for part in {id(env): env, **{id(part): part for part in parts or []}}.values():
        part._seeds = [None] * part.num_envs  # the generator goes on from its state, not from a seed
        part.reset_infos = [{} for _ in range(part.num_envs)]
        part._actions, part._needs_reset = None, False


def _read_train_state(model: BaseAlgorithm, env: Any, parts: list[Any], path: Path) -> _StateReader:
    """Check the training state at ``path`` against ``model`` and its env; return the reader holding its assignments."""
    layout = _state_layout(env, parts, model)

    def expected(name: str, shape: tuple[int, ...], dtype: np.dtype) -> str | None:
        if name == "meta":
            fits = shape == () and dtype.kind == "U" and dtype.itemsize <= _MAX_META_BYTES
            return None if fits else f"the meta must be one JSON string of at most {_MAX_META_BYTES} bytes"
        if name in layout and (shape, dtype) != layout[name]:
            return f"the env's is {layout[name][0]} of {layout[name][1]}"
        return None  # an array of an attribute that is rebuilt (never read), or unknown (refused below)

    with checked_npz(path, expected) as (data, members):
        if "meta" not in members:
            raise ValueError("it has no meta")
        meta = json.loads(str(data["meta"]))
        if not isinstance(meta, dict) or not set(meta) <= _META_KEYS:
            raise ValueError(f"its meta must be a JSON object of {sorted(_META_KEYS)}, got {str(meta)[:80]!r}")
        saved_parts = [meta, *meta.get("parts", [])]
        if meta.get("n_envs") != env.num_envs or len(saved_parts) != len(parts):
            raise ValueError(
                f"it holds {meta.get('n_envs')!r:.20} slots of {len(saved_parts)} config(s), the model's env "
                f"{env.num_envs} of {len(parts)}"
            )
        reader = _StateReader(data, layout)
        for c, (part, saved) in enumerate(zip(parts, saved_parts, strict=True)):
            reader.part(part, saved, f"part{c}." if c else "")
        reader.generators(model, meta, parts[0])
        unknown = sorted(set(members) - reader.read - reader.unread - {"meta"})
        if unknown:
            raise ValueError(f"it holds arrays this run's state has not: {unknown[:5]}")
    return reader


def _numpy_state(value: Any, keys: np.ndarray) -> tuple[Any, ...]:
    """Return NumPy's global generator state from a training state's meta and keys, checked on a fresh generator."""
    if not isinstance(value, list) or len(value) != 4:
        raise ValueError("its NumPy generator state (`numpy`, `numpy_keys`) is missing or not [name, pos, has_gauss, gauss]")
    name, *rest = value
    state = (name, keys, *rest)
    try:
        np.random.RandomState().set_state(state)  # type: ignore[arg-type]  # its parts are checked right here
    except (TypeError, ValueError, OverflowError) as error:
        raise ValueError(f"its NumPy generator state is not one: {error}") from None
    return state


def _python_state(value: Any) -> tuple[Any, ...]:
    """Return Python's generator state from a training state's meta, checked on a fresh generator."""
    if not (isinstance(value, list) and len(value) == 3 and isinstance(value[1], list)):
        raise ValueError("its Python generator state (`python`) is missing or not [version, [internal state], gauss]")
    state = (value[0], tuple(value[1]), value[2])
    try:
        random.Random().setstate(state)
    except (TypeError, ValueError, OverflowError) as error:
        raise ValueError(f"its Python generator state is not one: {error}") from None
    return state
