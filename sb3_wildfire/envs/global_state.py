"""The global state beside each drone's observation, for a critic that sees the whole forest (MAPPO).

:class:`GlobalStateVecEnv` wraps a :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv`: each slot observes a
``Dict`` of its drone's features (``"obs"``, what the actor reads) and the state of its forest (``"state"``,
what the critic reads), as Yu et al. (2022, "The Surprising Effectiveness of PPO in Cooperative Multi-Agent
Games") give MAPPO's centralised critic an agent-specific global state.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvObs, VecEnvStepReturn, VecEnvWrapper

from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.simulator import WildfireSimulator

__all__ = [
    "STATE_PLANES",
    "GlobalStateVecEnv",
    "global_observation_space",
    "global_state_space",
    "observes_global_state",
    "slot_states",
    "wrap_for",
]

#: The planes of a slot's ``"state"``: the forest's :meth:`~sb3_wildfire.envs.simulator.WildfireSimulator.state`
#: scaled to order 1, then the slot's own drone as a one-hot plane (whose value the critic estimates).
STATE_PLANES = ("cells", "temperature", "drones", "own_drone")


def global_state_space(config: WildfireConfig) -> spaces.Box:
    """Return the Box of one slot's ``"state"``: ``(4, N, N)`` float32 planes of :data:`STATE_PLANES`.

    Cell states stay 0 (healthy), 1 (burning), 2 (burned); the temperature is in units of ``max_temperature``,
    the drones per cell in units of ``n_drones``, and the last plane is 1 on the slot's own drone's cell.
    """
    size = config.grid_size
    high = np.ones((len(STATE_PLANES), size, size), dtype=np.float32)
    high[0] = 2.0
    return spaces.Box(low=np.zeros_like(high), high=high, dtype=np.float32)


def global_observation_space(config: WildfireConfig) -> spaces.Dict:
    """Return the ``Dict`` a slot of :class:`GlobalStateVecEnv` observes: ``"obs"`` (the drone's features) and ``"state"``."""
    from sb3_wildfire.envs.spaces import drone_observation_space

    return spaces.Dict({"obs": drone_observation_space(config), "state": global_state_space(config)})


def slot_states(sim: WildfireSimulator, forests: np.ndarray | None = None) -> np.ndarray:
    """Return the ``"state"`` of every drone of ``forests`` (all when ``None``), ``(n_forests * n_drones, 4, N, N)``.

    Drone ``d`` of the ``f``-th forest is row ``f * n_drones + d``, as the slots of the vector env are.

    :param sim: the simulator
    :param forests: indices of its forests
    """
    config = sim.config
    scale = np.array([1.0, 1.0 / config.max_temperature, 1.0 / config.n_drones], dtype=np.float32)[:, None, None]
    state = sim.state(forests) * scale
    n_forests, n_drones, size = len(state), config.n_drones, config.grid_size
    planes = np.zeros((n_forests, n_drones, len(STATE_PLANES), size, size), dtype=np.float32)
    planes[:, :, :3] = state[:, None]
    cells = sim.drones.cell if forests is None else sim.drones.cell[forests]  # (n_forests, n_drones) flat cells
    own = np.zeros((n_forests, n_drones, size * size), dtype=np.float32)
    np.put_along_axis(own, cells[:, :, None], 1.0, axis=2)
    planes[:, :, 3] = own.reshape(n_forests, n_drones, size, size)
    return planes.reshape(n_forests * n_drones, len(STATE_PLANES), size, size)


class GlobalStateVecEnv(VecEnvWrapper):
    """A :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` whose slots observe ``{"obs": ..., "state": ...}``.

    ``"obs"`` is the drone's own features, as the wrapped env gives them; ``"state"`` is its forest's global
    state with the drone marked (:func:`global_state_space`), so every slot of a forest sees the same first
    three planes. Infos are the wrapped env's, with ``terminal_observation`` a ``Dict`` of the fire's last
    step (SB3 bootstraps a truncated fire's value from it). Attributes and methods not defined here
    (``config``, ``n_drones``, ``sim``, ``seed``, ...) are the wrapped env's.

    :param venv: the vector env (one slot per drone) to wrap
    """

    def __init__(self, venv: VecEnv) -> None:
        from sb3_wildfire.envs.vec_env import WildfireVecEnv

        if not isinstance(venv, WildfireVecEnv):
            raise TypeError(f"`venv` must be a WildfireVecEnv (the batched backend), got {type(venv).__name__}")
        observation_space = spaces.Dict({"obs": venv.observation_space, "state": global_state_space(venv.config)})
        super().__init__(venv, observation_space=observation_space)
        self._terminal: dict[int, np.ndarray] = {}
        venv.on_fires_end = self._keep_terminal_states

    def _keep_terminal_states(self, forests: np.ndarray) -> None:
        """Keep the state of the slots of ``forests``, whose fire just ended, before the wrapped env resets them."""
        n_drones = self.venv.n_drones  # type: ignore[attr-defined]
        states = slot_states(self.venv.sim, forests)  # type: ignore[attr-defined]
        for i, forest in enumerate(forests.tolist()):
            for drone in range(n_drones):
                self._terminal[forest * n_drones + drone] = states[i * n_drones + drone]

    def _observe(self, observations: np.ndarray) -> dict[str, np.ndarray]:
        return {"obs": observations, "state": slot_states(self.venv.sim)}  # type: ignore[attr-defined]

    def reset(self) -> VecEnvObs:
        self._terminal.clear()
        return self._observe(self.venv.reset())  # type: ignore[arg-type]

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = self.venv.step_wait()
        for slot, state in self._terminal.items():
            infos[slot]["terminal_observation"] = {"obs": infos[slot]["terminal_observation"], "state": state}
        self._terminal.clear()
        return self._observe(observations), rewards, dones, infos  # type: ignore[arg-type]


def observes_global_state(model: Any) -> bool:
    """Say whether ``model``'s observation space is :class:`GlobalStateVecEnv`'s (a ``Dict`` of ``obs`` and ``state``)."""
    space = getattr(model, "observation_space", None)
    return isinstance(space, spaces.Dict) and set(space.spaces) == {"obs", "state"}


def wrap_for(model: Any, env: VecEnv) -> VecEnv:
    """Return ``env`` as ``model`` observes it: in a :class:`GlobalStateVecEnv` for a model that reads the state.

    A model of another observation space (any model but MAPPO's), or an env already wrapped, gets ``env`` itself.

    :param model: an SB3 model, or anything with ``predict``
    :param env: a :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv`
    """
    if observes_global_state(model) and not isinstance(env, GlobalStateVecEnv):
        return GlobalStateVecEnv(env)
    return env
