"""The second backend of ``make_vec_env``: SuperSuit's wrappers on the PettingZoo env, flattened by SuperSuit.

``make_vec_env(n_envs, wrappers=[...])`` composes the given PettingZoo wrappers (SuperSuit's, or any
function from a ``ParallelEnv`` to a ``ParallelEnv``) on :func:`~sb3_wildfire.parallel_env`, flattens the
drones into slots with SuperSuit's ``pettingzoo_env_to_vec_env_v1`` and stacks ``n_envs`` copies with
``concat_vec_envs_v1``, then presents the result as an SB3 ``VecEnv`` with the same contract as the
batched :class:`~sb3_wildfire.WildfireVecEnv`: slot ``i`` is drone ``i % n_drones`` of forest
``i // n_drones``; ``seed()`` takes effect at the next ``reset()`` (forest ``k`` is reset with ``seed + k``,
SuperSuit's rule); a fire's last step carries ``terminal_observation``, ``TimeLimit.truncated``,
``episode`` and ``episode_components`` as well as the env's own ``score``, ``burned_fraction`` and
``episode_length``, so SB3's ``ep_info_buffer``, ``evaluate_policy`` and
:class:`~sb3_wildfire.callbacks.WildfireMetricsCallback` work on it unchanged.

Use it for what SuperSuit adds: ``frame_stack_v1`` (a memory of the last observations),
``pad_observations_v0`` and ``pad_action_space_v0`` (teams of mixed spaces), observation lambdas and so
on. It steps forests one by one in Python, so it is an order of magnitude
slower than the batched backend (``sb3-wildfire bench`` prints both). SuperSuit 3.11's ``black_death_v3``
ends an episode only when every agent is both terminated and truncated, so it never ends a fire here (the
upstream fix, SuperSuit pull request 265, came after 3.11.0); the drones of this env never drop out, so
black death has nothing to do here anyway.

Two things SuperSuit does that this backend undoes: SuperSuit's SB3 wrapper has no ``seed()``, which SB3
calls when a model is built with a seed; and its vector env merges the next fire's reset info over the
last step's info, which would replace the final ``score`` by the new fire's. Here the last step's info is
kept (the reset info of the new fire is dropped, as SB3's own ``DummyVecEnv`` does).

The action masks are :meth:`~sb3_wildfire.envs.slots.DroneSlotsVecEnv.action_masks`, read from each
forest's env, as on the batched backend; the PettingZoo env's ``action_mask`` info is left out of the
slots' infos (on a fire's last step it would be the finished fire's, not the next one's), so both backends'
infos have the same keys.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from pettingzoo import ParallelEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn

from sb3_wildfire.common.validation import check_int, check_seed
from sb3_wildfire.envs.pettingzoo_env import parallel_env
from sb3_wildfire.envs.slots import DroneSlotsVecEnv

__all__ = ["SuperSuitVecEnv"]

#: A PettingZoo wrapper: a ``ParallelEnv`` in, a ``ParallelEnv`` out (``lambda env: ss.frame_stack_v1(env, 4)``).
Wrapper = Callable[[ParallelEnv], ParallelEnv]


def _markov_vector_env(par_env: ParallelEnv) -> Any:
    """Return SuperSuit's vector env of ``par_env``'s agents, keeping a fire's last info over the next reset's."""
    from supersuit.vector.markov_vector_wrapper import MarkovVectorEnv

    class _KeepLastInfo(MarkovVectorEnv):
        _stepping = False

        def step(self, actions: Any) -> Any:
            self._stepping = True
            try:
                return super().step(actions)
            finally:
                self._stepping = False

        def reset(self, seed: int | None = None, options: dict | None = None) -> Any:
            observations, infos = super().reset(seed=seed, options=options)
            if self._stepping:  # the automatic reset after a fire: its info would overwrite the last step's
                return observations, [{} for _ in infos]
            return observations, infos

    return _KeepLastInfo(par_env, black_death=False)


def _without_mask(info: dict[str, Any]) -> dict[str, Any]:
    """Return a copy of ``info`` without the PettingZoo env's ``action_mask`` (the slots' masks are ``action_masks()``)."""
    info = dict(info)
    info.pop("action_mask", None)
    return info


class SuperSuitVecEnv(DroneSlotsVecEnv):
    """``n_envs`` PettingZoo envs, each passed through ``wrappers``, flattened by SuperSuit into SB3 slots.

    :param n_envs: number of forests (each its own PettingZoo env)
    :param wrappers: PettingZoo wrappers applied in order to each env (an empty sequence: none)
    :param seed: seed for the first ``reset()`` (``None``: fresh entropy)
    :param env_kwargs: keyword arguments of :func:`~sb3_wildfire.parallel_env` (``scenario`` included)
    """

    def __init__(self, n_envs: int = 1, wrappers: Sequence[Wrapper] = (), seed: int | None = None, **env_kwargs: Any) -> None:
        import supersuit as ss

        self.n_forests = check_int("n_envs", n_envs, 1)
        seed = check_seed("seed", seed)
        wrappers = list(wrappers)
        for index, wrapper in enumerate(wrappers):
            if not callable(wrapper):
                raise TypeError(
                    f"`wrappers[{index}]` must be a function from a PettingZoo ParallelEnv to a ParallelEnv "
                    f"(lambda env: supersuit.frame_stack_v1(env, 4), say), got {wrapper!r}"
                )

        def build() -> Any:
            env = parallel_env(**env_kwargs)
            for wrapper in wrappers:
                env = wrapper(env)
            return _markov_vector_env(env)

        first = build()
        self.config = first.par_env.unwrapped.config.require_drones()
        self.n_drones = self.config.n_drones
        self.reward_names = self.config.reward_names
        self._reward_info_keys = tuple(f"reward_{name}" for name in self.reward_names)
        self._venv = ss.concat_vec_envs_v1(first, self.n_forests, num_cpus=0, base_class="gymnasium")
        # concat_vec_envs_v1 copies its env n_envs times: one build is enough
        self.render_mode = None
        super().__init__(self._venv.num_envs, self._venv.observation_space, self._venv.action_space)
        self._start_slots(seed)  # seed(): forest k is reset with seed + k at the next reset()

    def reset(self) -> VecEnvObs:
        self._needs_reset = False
        seed = self._seeds[0] if self._seeds else None
        observations, infos = self._venv.reset(seed=seed)
        self.reset_infos = [_without_mask(info) for info in infos]
        self._returns[:] = 0.0
        self._component_sums[:] = 0.0
        self._reset_seeds()
        self._reset_options()
        return observations

    def step_async(self, actions: np.ndarray) -> None:
        if self._needs_reset:
            raise RuntimeError("step() called before reset(): call reset() first (the forests have no fire yet)")
        self._actions = np.asarray(actions).reshape(self.num_envs, *(self.action_space.shape or ()))

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        observations, rewards, terminated, truncated, infos = self._venv.step(self._actions)
        self._actions = None
        dones = np.asarray(terminated, dtype=bool) | np.asarray(truncated, dtype=bool)
        rewards = np.asarray(rewards, dtype=np.float32)
        self._returns += rewards
        for slot, info in enumerate(infos):
            self._component_sums[slot] += [info.get(key, 0.0) for key in self._reward_info_keys]
        infos = [_without_mask(info) for info in infos]
        elapsed = round(time.perf_counter() - self._t_start, 6)
        for slot in np.flatnonzero(dones).tolist():
            info = infos[slot]
            info["TimeLimit.truncated"] = bool(truncated[slot]) and not bool(terminated[slot])
            info["episode"] = {"r": float(self._returns[slot]), "l": int(info.get("episode_length", 0)), "t": elapsed}
            info["episode_components"] = dict(zip(self.reward_names, self._component_sums[slot].tolist(), strict=True))
            self._returns[slot] = 0.0
            self._component_sums[slot] = 0.0
        for slot in np.flatnonzero(~dones).tolist():
            infos[slot]["TimeLimit.truncated"] = False
        return observations, rewards, dones, infos

    def close(self) -> None:
        self._venv.close()

    def get_images(self) -> Sequence[np.ndarray | None]:
        return [None] * self.num_envs

    def _drone_masks(self) -> np.ndarray:
        # each forest's env, as the wrappers left it: after a fire ends, SuperSuit has reset it already
        return np.stack([forest.par_env.unwrapped.action_masks() for forest in self._venv.vec_envs])

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise AttributeError(f"set_attr({attr_name!r}): the SuperSuit backend's envs are fixed when it is built")
