"""One SB3 ``VecEnv`` over forests of several grid sizes and team sizes, for one policy trained on them all.

:class:`MixedWildfireVecEnv` is one :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` per config, its slots the
concatenation of theirs. :func:`~sb3_wildfire.envs.vec_env.make_vec_env` builds it when ``grid_size`` or
``n_drones`` is a list: ``make_vec_env(n_envs=8, grid_size=[24, 32, 48, 64], n_drones=[2, 3, 5, 8])``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn, tile_images

from sb3_wildfire.common.validation import check_seed
from sb3_wildfire.envs.config import WildfireConfig, check_render_mode
from sb3_wildfire.envs.drones import N_ACTIONS
from sb3_wildfire.envs.mixing import (
    MIXED_KEYS,
    config_label,
    env_configs,
    is_mixed,
    reference_config,
    split_counts,
    split_env_kwargs,
)
from sb3_wildfire.envs.scenarios import scenario_kwargs
from sb3_wildfire.envs.slots import DroneSlotsVecEnv
from sb3_wildfire.envs.spaces import drone_observation_space
from sb3_wildfire.envs.vec_env import WildfireVecEnv

__all__ = [
    "MIXED_KEYS",
    "MixedWildfireVecEnv",
    "config_label",
    "env_configs",
    "is_mixed",
    "make_mixed_vec_env",
    "reference_config",
    "split_counts",
    "split_env_kwargs",
]

#: The features measured in cells (a drone's offsets and distances), which the mix scales to its largest grid.
_GRID_FEATURES = 5


class MixedWildfireVecEnv(DroneSlotsVecEnv):
    """Forests of several configs (grid sizes, team sizes) as one SB3 ``VecEnv``: one slot per drone of each forest.

    It holds one :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` per config (:attr:`envs`), the ``n_envs``
    forests split among them as evenly as possible (the first configs get one more); its slots are theirs,
    concatenated in the order of the configs. Steps, auto-resets and infos are the sub-envs' (``score``,
    ``episode``, ``reward_<name>``, ``terminal_observation``, ``TimeLimit.truncated``).

    **Scaling.** The observation space is one ``Box``: the largest grid's (the *reference*,
    :attr:`reference_config`). Every slot's offsets and distances (features 0-4) are emitted in units of the
    reference grid: multiplied by ``reference / grid_size`` of the slot's own grid, so every value stays within
    the reference space's bounds, and a model whose grid-relative scale is ``2 / reference`` (the scale a tuned
    preset gives on this space) sees each slot in units of half that slot's own grid: what
    :func:`~sb3_wildfire.torch_layers.rescale_for` gives a model on a plain env of that grid. The other features
    are as the sub-env gives them; all configs must observe the same features with the same bounds.

    **Seeding.** ``seed(s)`` (or ``seed`` at construction) gives sub-env ``c`` a seed drawn from
    ``np.random.SeedSequence(s)``'s ``c``-th child, applied at the next ``reset()``: seeded runs repeat bit for bit.

    ``get_attr``, ``set_attr``, ``env_method`` and ``env_is_wrapped`` follow SB3's per-slot semantics: an
    attribute of this env (``observation_space``, :attr:`forest_starts`, :attr:`reference_config`, ...) for every
    requested slot, else each slot's sub-env's (``get_attr("n_drones")`` is each slot's team size,
    ``get_attr("config")`` its config); ``set_attr`` sets it on the sub-envs of the requested slots, which must
    cover each of those sub-envs whole (its slots share one simulator); ``env_method`` calls each requested
    sub-env's method (``action_masks`` gives each slot its row). :meth:`action_masks` is ``(num_envs, 8)``.

    :param n_envs: number of forests, split among the configs (at least one each)
    :param configs: the keyword arguments of each config (``grid_size``, ``n_drones``, ...), or
        :class:`WildfireConfig` objects; at least one, all different
    :param seed: seed for the first ``reset()`` (``None``: fresh entropy)
    :param render_mode: ``None`` or ``"rgb_array"`` (one frame per slot, of its forest)
    """

    envs: list[WildfireVecEnv]

    def __init__(
        self,
        n_envs: int,
        configs: Sequence[Mapping[str, Any] | WildfireConfig],
        seed: int | None = None,
        render_mode: str | None = None,
    ) -> None:
        if isinstance(configs, (str, bytes, Mapping)) or not isinstance(configs, Sequence) or not configs:
            raise ValueError(f"`configs` must be a non-empty list of env keyword dicts or WildfireConfigs, got {configs!r}")
        kwargs = [dataclasses.asdict(c) if isinstance(c, WildfireConfig) else dict(c) for c in configs]
        parsed = [WildfireConfig(**kw).require_drones() for kw in kwargs]
        labels = [config_label(config) for config in parsed]
        if any(parsed.count(config) > 1 for config in parsed):
            raise ValueError(f"the configs of a mix must differ, got {labels}")
        counts = split_counts(n_envs, len(parsed))
        seed = check_seed("seed", seed)
        self.render_mode = check_render_mode(render_mode, ("rgb_array",))
        reference = reference_config(parsed)
        space = drone_observation_space(reference)
        for config, label in zip(parsed, labels, strict=True):
            other = drone_observation_space(config)
            if other.shape != space.shape:
                raise ValueError(
                    f"the configs of a mix must observe the same features: {label} gives {other.shape[0]} per drone, "
                    f"{config_label(reference)} {space.shape[0]}"
                )
            rest = slice(_GRID_FEATURES, None)
            if not (np.array_equal(other.low[rest], space.low[rest]) and np.array_equal(other.high[rest], space.high[rest])):
                raise ValueError(
                    f"the configs of a mix must bound their features alike beyond the grid's (features {_GRID_FEATURES} on): "
                    f"{label} differs from {config_label(reference)} (max_temperature, wind_speed or terrain)"
                )
        self.envs = [WildfireVecEnv(n_envs=n, render_mode=render_mode, **kw) for n, kw in zip(counts, kwargs, strict=True)]
        self.configs = [env.config for env in self.envs]
        self.reference_config = reference_config(self.configs)
        obs_space = self.envs[self.configs.index(self.reference_config)].observation_space
        self.reward_names = self.envs[0].reward_names
        if any(env.reward_names != self.reward_names for env in self.envs):
            raise ValueError(f"the configs of a mix must have the same reward components, got {labels}")
        sizes = [env.num_envs for env in self.envs]
        #: the first slot of each sub-env, and one past the last
        self.env_bounds = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        #: each slot's sub-env
        self.slot_env = np.repeat(np.arange(len(self.envs)), sizes)
        self._forest_starts = np.concatenate(
            [start + np.arange(0, env.num_envs, env.n_drones) for start, env in zip(self.env_bounds, self.envs, strict=False)]
        ).astype(np.int64)
        self.n_forests = len(self._forest_starts)
        # features 0-4 of each slot multiplied by reference / grid_size of its grid
        largest = self.reference_config.grid_size
        self._factors = [np.float32(largest / config.grid_size) for config in self.configs]
        super().__init__(self.env_bounds[-1].item(), obs_space, self.envs[0].action_space)
        self.metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}
        self._start_slots(seed)

    @property
    def forest_starts(self) -> np.ndarray:
        """The first slot of every forest, in slot order: a forest's slots run to the next one's."""
        return self._forest_starts

    # ---------------------------------------------------------------- the contract
    def _scaled(self, observations: np.ndarray, env: int) -> np.ndarray:
        """Return a sub-env's observations (a new array when scaled) in units of the reference grid."""
        factor = self._factors[env]
        if factor == 1:
            return observations
        observations = observations.copy()
        observations[..., :_GRID_FEATURES] *= factor
        return observations

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Store ``seed`` (``seed + i`` for slot ``i``, as SB3 does) and give each sub-env its derived seed.

        Sub-env ``c`` gets ``SeedSequence(seed)``'s ``c``-th child's first 32-bit word; all take effect at
        the next ``reset()``. ``None`` keeps the sub-envs' own generators.
        """
        if check_seed("seed", seed) is None:
            for env in self.envs:
                env.seed(None)
            self._seeds = [None] * self.num_envs
            return self._seeds
        children = np.random.SeedSequence(seed).spawn(len(self.envs))
        for env, child in zip(self.envs, children, strict=True):
            env.seed(int(child.generate_state(1, dtype=np.uint32)[0]))
        return super().seed(seed)

    def reset(self) -> VecEnvObs:
        self._needs_reset = False
        observations = [self._scaled(env.reset(), c) for c, env in enumerate(self.envs)]  # type: ignore[arg-type]
        self.reset_infos = [info for env in self.envs for info in env.reset_infos]
        self._reset_seeds()
        self._reset_options()
        return np.concatenate(observations)

    def step_async(self, actions: np.ndarray) -> None:
        if self._needs_reset:
            raise RuntimeError("step() called before reset(): call reset() first (the forests have no fire yet)")
        actions = np.asarray(actions)
        if actions.shape not in ((self.num_envs,), (self.num_envs, 1)):
            raise ValueError(f"`actions` must have shape ({self.num_envs},), got {actions.shape}")
        if actions.dtype.kind not in "iu" or actions.min() < 0 or actions.max() >= N_ACTIONS:
            raise ValueError(
                f"`actions` must be integers in [0, {N_ACTIONS - 1}], got {actions.dtype} values {np.unique(actions)[:10]}"
            )
        actions = actions.reshape(self.num_envs)
        for c, env in enumerate(self.envs):
            env.step_async(actions[self.env_bounds[c] : self.env_bounds[c + 1]])

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = [], [], [], []
        for c, env in enumerate(self.envs):
            obs, reward, done, info = env.step_wait()
            observations.append(self._scaled(obs, c))  # type: ignore[arg-type]
            if self._factors[c] != 1:
                for slot in np.flatnonzero(done).tolist():
                    info[slot]["terminal_observation"] = self._scaled(info[slot]["terminal_observation"], c)
            rewards.append(reward)
            dones.append(done)
            infos.extend(info)
        self.reset_infos = [info for env in self.envs for info in env.reset_infos]
        return np.concatenate(observations), np.concatenate(rewards), np.concatenate(dones), infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def action_masks(self) -> np.ndarray:
        """Return which move each slot's drone may make, ``(num_envs, 8)`` bool: the sub-envs' masks, concatenated."""
        return np.concatenate([env.action_masks() for env in self.envs])

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [image for env in self.envs for image in env.get_images()]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """Return every forest's frame tiled, each forest once, smaller frames padded (black) to the largest.

        Frames of different grids may differ by a few pixels; other modes are the base class's.
        """
        if self.render_mode == "rgb_array" and mode in (None, "rgb_array"):
            frames = [env.sim.frame(b) for env in self.envs for b in range(env.n_forests)]
            height, width = max(f.shape[0] for f in frames), max(f.shape[1] for f in frames)
            padded = [np.pad(f, ((0, height - f.shape[0]), (0, width - f.shape[1]), (0, 0))) for f in frames]
            return tile_images(padded)
        return super().render(mode)

    # ------------------------------------------------------ attributes and methods
    def _by_env(self, indices: VecEnvIndices) -> dict[int, list[int]]:
        """Return the requested slots grouped by sub-env, as the sub-env's own slot indices."""
        groups: dict[int, list[int]] = {}
        for slot in self._slots(indices):
            c = int(self.slot_env[slot])
            groups.setdefault(c, []).append(int(slot) - int(self.env_bounds[c]))
        return groups

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if hasattr(self, attr_name):
            return super().get_attr(attr_name, indices)
        return [getattr(self.envs[self.slot_env[slot]], attr_name) for slot in self._slots(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        groups = self._by_env(indices)
        for c, slots in groups.items():
            if sorted(set(slots)) != list(range(self.envs[c].num_envs)):
                raise ValueError(
                    f"set_attr({attr_name!r}) must target every slot of a config ({config_label(self.configs[c])}: "
                    f"slots {self.env_bounds[c]} to {self.env_bounds[c + 1] - 1} share one simulator), "
                    f"got indices {self._slots(indices)}"
                )
        for c in groups:
            self.envs[c].set_attr(attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        results: dict[tuple[int, int], Any] = {}
        for c, slots in self._by_env(indices).items():
            answers = self.envs[c].env_method(method_name, *method_args, indices=slots, **method_kwargs)
            results.update(((c, slot), answer) for slot, answer in zip(slots, answers, strict=True))
        return [results[int(self.slot_env[s]), int(s) - int(self.env_bounds[self.slot_env[s]])] for s in self._slots(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Say which slots are wrapped in ``wrapper_class``: none, but ``Monitor`` counts as present (as the sub-envs say)."""
        return [self.envs[self.slot_env[slot]].env_is_wrapped(wrapper_class, [0])[0] for slot in self._slots(indices)]


def make_mixed_vec_env(n_envs: int = 1, seed: int | None = None, **env_kwargs: Any) -> MixedWildfireVecEnv:
    """Return the :class:`MixedWildfireVecEnv` of ``env_kwargs`` whose ``grid_size`` or ``n_drones`` are lists.

    :param n_envs: number of forests, split among the configs
    :param seed: seed of the first ``reset()``
    :param env_kwargs: keyword arguments of the environment (lists for :data:`MIXED_KEYS`, zipped), ``render_mode``
        and ``scenario``
    """
    render_mode = env_kwargs.pop("render_mode", None)
    scenario = env_kwargs.pop("scenario", None)
    configs = [scenario_kwargs(scenario, kw) for kw in split_env_kwargs(env_kwargs)]
    return MixedWildfireVecEnv(n_envs=n_envs, configs=configs, seed=seed, render_mode=render_mode)
