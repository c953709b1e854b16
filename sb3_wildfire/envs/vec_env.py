"""Parameter sharing for Stable-Baselines3: every drone of every forest is one slot of a ``VecEnv``.

Slot ``i`` is drone ``i % n_drones`` of forest ``i // n_drones``. All forests step together as one batch of
the same simulator as the PettingZoo env, so SB3's single-agent algorithms train one shared policy on all
drones' experience: with ``DQN`` this is the paper's MADQN (one Q-network, one target network, one replay
buffer fed by every drone).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvObs, VecEnvStepReturn, tile_images

from sb3_wildfire.common.validation import check_int, check_seed
from sb3_wildfire.envs.config import WildfireConfig, check_render_mode
from sb3_wildfire.envs.drones import N_ACTIONS
from sb3_wildfire.envs.scenarios import scenario_kwargs
from sb3_wildfire.envs.simulator import WildfireSimulator
from sb3_wildfire.envs.slots import DroneSlotsVecEnv
from sb3_wildfire.envs.spaces import drone_action_space, drone_observation_space

__all__ = ["DroneSlotsVecEnv", "WildfireVecEnv", "make_vec_env"]


class WildfireVecEnv(DroneSlotsVecEnv):
    """``n_envs`` forests of ``n_drones`` drones as an SB3 ``VecEnv`` of ``n_envs * n_drones`` slots.

    It follows SB3's ``DummyVecEnv`` contract: bool dones; a finished forest is reset at once (only that
    forest), its slots' infos carrying ``terminal_observation`` and ``TimeLimit.truncated`` (true when
    ``max_cycles`` cut the fire); ``seed()`` takes effect at the next ``reset()``. Every slot's info holds
    ``reward_<name>`` for each reward component of ``reward_names`` (``reward_clean``, ``reward_temperature``,
    ``reward_help`` and any registered ones); on the last step of a fire also ``score``,
    ``burned_fraction``, ``episode_length``, ``episode`` (``{"r", "l", "t"}``: that drone's return, the
    length and the seconds since the env was built, as SB3's ``Monitor`` writes them, so episode statistics reach SB3's
    ``ep_info_buffer`` without a ``VecMonitor``) and ``episode_components`` (that drone's episode sum of
    each reward component, ``{"clean", "temperature", "help", ...}``).

    One ``np.random.Generator`` drives the whole batch: ``seed(s)`` (SB3 gives slot ``i`` the seed ``s + i``)
    reseeds it with ``s``, the first slot's seed, at the next ``reset()``. With ``n_envs=1`` and the same
    seed, the episodes are those of ``sb3_wildfire.parallel_env`` reset with that seed.

    The slots share one simulator, so ``get_attr`` returns the batch's attribute for every slot,
    ``set_attr`` changes it for all slots (indices must cover them all), and ``env_method`` calls it once
    per requested slot (``env_method("action_masks")`` gives each requested slot its row of :meth:`action_masks`).
    :meth:`action_masks` says which moves keep each slot's drone inside the grid, for sb3-contrib's
    ``MaskablePPO``; it is computed only when asked, so the step costs nothing more.

    :param n_envs: number of forests stepped together
    :param seed: seed for the first ``reset()`` (``None``: fresh entropy)
    :param render_mode: ``None`` or ``"rgb_array"`` (one frame per slot, of its forest)
    :param scenario: a named set of keywords (:data:`~sb3_wildfire.envs.scenarios.SCENARIOS`) that
        ``env_kwargs`` override
    :param env_kwargs: the environment's keyword arguments (``grid_size``, ``n_drones``, ...)
    """

    sim: WildfireSimulator
    n_forests: int
    n_drones: int
    #: Called as ``on_fires_end(forests)`` with the forests whose fire ended in a step, before they are reset (a
    #: wrapper reads their last state: :class:`~sb3_wildfire.envs.global_state.GlobalStateVecEnv`); ``None``: nothing.
    on_fires_end: Callable[[np.ndarray], None] | None = None

    def __init__(
        self,
        n_envs: int = 1,
        seed: int | None = None,
        render_mode: str | None = None,
        scenario: str | None = None,
        **env_kwargs: Any,
    ) -> None:
        self.n_forests = check_int("n_envs", n_envs, 1)
        seed = check_seed("seed", seed)
        self.render_mode = check_render_mode(render_mode, ("rgb_array",))
        config = WildfireConfig(**scenario_kwargs(scenario, env_kwargs)).require_drones()
        self.n_drones = config.n_drones
        self.sim = WildfireSimulator(self.n_forests, config)
        self.reward_names = self.sim.reward_names
        super().__init__(self.n_forests * self.n_drones, drone_observation_space(config), drone_action_space())
        self.metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}
        # a step's info per reward code (the few combinations of the components), copied for each slot
        keys, table = self.sim.reward_info_keys, self.sim.drones.reward_table
        self._step_infos = [{**dict(zip(keys, row, strict=True)), "TimeLimit.truncated": False} for row in table.tolist()]
        self._start_slots(seed)

    @property
    def config(self) -> WildfireConfig:
        """The model's parameters (``max_cycles`` may be changed with ``set_attr``)."""
        return self.sim.config

    # ---------------------------------------------------------------- the contract
    def reset(self) -> VecEnvObs:
        self._needs_reset = False
        if self._seeds[0] is not None:
            self.sim.seed(self._seeds[0])
        observations = self.sim.reset()
        self._returns[:] = 0.0
        self._component_sums[:] = 0.0
        self.reset_infos = [{} for _ in range(self.num_envs)]
        self._reset_seeds()
        self._reset_options()
        return observations.reshape(self.num_envs, -1)

    def step_async(self, actions: np.ndarray) -> None:
        if self._needs_reset:
            raise RuntimeError("step() called before reset(): call reset() first (the forests have no fire yet)")
        actions = np.asarray(actions)
        if actions.shape not in ((self.num_envs,), (self.num_envs, 1)):
            raise ValueError(f"`actions` must have shape ({self.num_envs},), got {actions.shape}")
        if actions.dtype.kind not in "iu" or actions.min() < 0 or actions.max() >= N_ACTIONS:  # integers in range
            raise ValueError(
                f"`actions` must be integers in [0, {N_ACTIONS - 1}], got {actions.dtype} values {np.unique(actions)[:10]}"
            )
        self._actions = actions.reshape(self.n_forests, self.n_drones).astype(np.int64, copy=False)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        result = self.sim.step(self._actions)
        self._actions = None
        n_drones = self.n_drones
        rewards = result.rewards.reshape(-1)
        self._returns += rewards
        components = result.reward_components.reshape(-1, len(self.reward_names))
        self._component_sums += components
        finished = result.terminated | result.truncated
        dones = finished.repeat(n_drones)
        observations = result.observations.reshape(self.num_envs, -1)
        step_infos = self._step_infos
        infos: list[dict[str, Any]] = [step_infos[code].copy() for code in result.reward_codes.reshape(-1).tolist()]
        done_forests = finished.nonzero()[0]
        if done_forests.size:
            now = time.perf_counter()
            terminal = observations.copy()
            for forest in done_forests.tolist():
                final = result.final_info(forest)
                length = final["episode_length"]
                elapsed = round(now - self._t_start, 6)
                truncated = bool(result.truncated[forest])
                for slot in range(forest * n_drones, (forest + 1) * n_drones):
                    infos[slot].update(
                        final,
                        terminal_observation=terminal[slot],
                        episode={"r": float(self._returns[slot]), "l": length, "t": elapsed},
                        episode_components=dict(zip(self.reward_names, self._component_sums[slot].tolist(), strict=True)),
                    )
                    infos[slot]["TimeLimit.truncated"] = truncated
                    self.reset_infos[slot] = {}
                self._returns[forest * n_drones : (forest + 1) * n_drones] = 0.0
                self._component_sums[forest * n_drones : (forest + 1) * n_drones] = 0.0
            if self.on_fires_end is not None:
                self.on_fires_end(done_forests)
            observations = self.sim.reset(done_forests).reshape(self.num_envs, -1)
        return observations, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        pass

    def _drone_masks(self) -> np.ndarray:
        return self.sim.action_masks()

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None] * self.num_envs
        frames = [self.sim.frame(b) for b in range(self.n_forests)]
        return [frames[slot // self.n_drones] for slot in range(self.num_envs)]

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """Return every forest's frame tiled, each forest once (``get_images`` has one frame per slot).

        SB3's base class would tile ``get_images()``, showing each forest ``n_drones`` times; this is what
        ``VecVideoRecorder`` records. Other modes are the base class's.
        """
        if self.render_mode == "rgb_array" and mode in (None, "rgb_array"):
            return tile_images([self.sim.frame(b) for b in range(self.n_forests)])
        return super().render(mode)

    # ------------------------------------------------------ attributes and methods
    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        slots = self._slots(indices)
        if sorted(set(slots)) != list(range(self.num_envs)):
            raise ValueError(
                f"set_attr({attr_name!r}) must target every slot (the {self.num_envs} slots share one simulator), "
                f"got indices {slots}"
            )
        if attr_name == "max_cycles":
            self.sim.set_max_cycles(value)
            return
        setattr(self, attr_name, value)

    @property
    def max_cycles(self) -> int:
        """The step cap of every forest."""
        return self.sim.max_cycles


def make_vec_env(n_envs: int = 1, seed: int | None = None, wrappers: Sequence[Any] | None = None, **env_kwargs: Any) -> VecEnv:
    """Return an SB3 ``VecEnv`` of ``n_envs`` forests: ``n_envs * n_drones`` slots, one per drone.

    By default the batched :class:`WildfireVecEnv` (every forest stepped as one array). With ``wrappers``
    (a sequence of PettingZoo wrappers, e.g. ``[lambda env: supersuit.frame_stack_v1(env, 4)]``; ``[]`` for
    none), SuperSuit's pipeline instead: the wrappers composed on the PettingZoo env, flattened by SuperSuit
    (:class:`~sb3_wildfire.envs.supersuit_vec_env.SuperSuitVecEnv`), with the same slots and infos.

    With a list for ``grid_size`` or ``n_drones`` (``grid_size=[24, 32, 48, 64], n_drones=[2, 3, 5, 8]``), a
    :class:`~sb3_wildfire.envs.mixed.MixedWildfireVecEnv`: the lists zipped into configs (a single value is every
    config's), the ``n_envs`` forests split among them as evenly as possible (batched backend only).

    :param n_envs: number of forests
    :param seed: seed of the first ``reset()``
    :param wrappers: PettingZoo wrappers for SuperSuit's backend (``None``: the batched backend)
    :param env_kwargs: keyword arguments of the environment (and ``render_mode``, ``scenario``)
    """
    from sb3_wildfire.envs.mixed import make_mixed_vec_env
    from sb3_wildfire.envs.mixing import is_mixed

    if is_mixed(env_kwargs):
        if wrappers is not None:
            raise ValueError(
                "`wrappers` (SuperSuit's backend) takes one config: a list for `grid_size` or `n_drones` "
                "(a mix) needs the batched backend, wrappers=None"
            )
        return make_mixed_vec_env(n_envs=n_envs, seed=seed, **env_kwargs)
    if wrappers is not None:
        if isinstance(wrappers, (str, bytes)) or not isinstance(wrappers, Sequence):
            raise TypeError(f"`wrappers` must be a list of PettingZoo wrappers or None, got {wrappers!r}")
        from sb3_wildfire.envs.supersuit_vec_env import SuperSuitVecEnv

        return SuperSuitVecEnv(n_envs=n_envs, wrappers=wrappers, seed=seed, **env_kwargs)
    return WildfireVecEnv(n_envs=n_envs, seed=seed, **env_kwargs)
