"""The global state as a ``VecEnv`` wrapper, kept for code written against it: prefer ``observation="global_state"``.

The registry of observations (:mod:`sb3_wildfire.envs.observations`) gives every face the global state beside each
drone's features: build the env with ``observation="global_state"``. :class:`GlobalStateVecEnv` adds the same
``{"obs": ..., "state": ...}`` to a :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` of the paper's features, bit
for bit (a test compares them), as Yu et al. (2022, "The Surprising Effectiveness of PPO in Cooperative
Multi-Agent Games") give MAPPO's centralised critic an agent-specific global state.
"""

from __future__ import annotations

import warnings
from typing import Any

import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvObs, VecEnvStepReturn, VecEnvWrapper

from sb3_wildfire.common.validation import user_stacklevel
from sb3_wildfire.envs import observations
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.observations import STATE_PLANES, global_state_space
from sb3_wildfire.envs.simulator import WildfireSimulator
from sb3_wildfire.envs.vec_env import WildfireVecEnv

__all__ = [
    "STATE_PLANES",
    "GlobalStateVecEnv",
    "global_observation_space",
    "global_state_space",
    "observes_global_state",
    "slot_states",
    "wrap_for",
]


def global_observation_space(config: WildfireConfig) -> spaces.Dict:
    """Return the ``Dict`` of ``observation="global_state"``: ``"obs"`` (the drone's features) and ``"state"``."""
    space = observations.OBSERVATIONS["global_state"].space_for(config.replace(observation="global_state"))
    assert isinstance(space, spaces.Dict)
    return space


def slot_states(sim: WildfireSimulator, forests: np.ndarray | None = None) -> np.ndarray:
    """Return the ``"state"`` of every drone of ``forests`` (all when ``None``), one row per slot, ``(F * M, 4, N, N)``.

    Drone ``d`` of the ``f``-th forest is row ``f * n_drones + d``, as the slots of the vector env are.
    """
    states = observations.slot_states(sim, forests)
    return states.reshape(-1, *states.shape[2:])


class GlobalStateVecEnv(VecEnvWrapper):
    """A :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` whose slots observe ``{"obs": ..., "state": ...}``.

    Deprecated: build the env with ``observation="global_state"``, which every face reads. ``"obs"`` is the
    drone's own features, as the wrapped env gives them; ``"state"`` is its forest's state with the drone marked
    (:func:`~sb3_wildfire.envs.observations.global_state_space`). Infos are the wrapped env's, with
    ``terminal_observation`` a ``Dict`` of the fire's last step. Attributes and methods not defined here
    (``config``, ``n_drones``, ``sim``, ``seed``, ...) are the wrapped env's.

    :param venv: the vector env (one slot per drone, observing the paper's features) to wrap
    """

    def __init__(self, venv: VecEnv) -> None:
        warnings.warn(
            "GlobalStateVecEnv is deprecated: build the env with observation='global_state' "
            "(WildfireVecEnv(..., observation='global_state')), which every face reads",
            DeprecationWarning,
            stacklevel=user_stacklevel(),
        )
        if not isinstance(venv, WildfireVecEnv) or venv.config.observation != "features":
            kind = type(venv).__name__ if not isinstance(venv, WildfireVecEnv) else f"observation={venv.config.observation!r}"
            raise TypeError(f"`venv` must be a WildfireVecEnv of the paper's features (the batched backend), got {kind}")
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

    def _observe(self, features: np.ndarray) -> dict[str, np.ndarray]:
        return {"obs": features, "state": slot_states(self.venv.sim)}  # type: ignore[attr-defined]

    def reset(self) -> VecEnvObs:
        self._terminal.clear()
        return self._observe(self.venv.reset())  # type: ignore[arg-type]

    def step_wait(self) -> VecEnvStepReturn:
        features, rewards, dones, infos = self.venv.step_wait()
        for slot, state in self._terminal.items():
            infos[slot]["terminal_observation"] = {"obs": infos[slot]["terminal_observation"], "state": state}
        self._terminal.clear()
        return self._observe(features), rewards, dones, infos  # type: ignore[arg-type]


def observes_global_state(model: Any) -> bool:
    """Say whether ``model``'s observation space is ``observation="global_state"``'s (a ``Dict`` of ``obs`` and ``state``)."""
    space = getattr(model, "observation_space", None)
    return isinstance(space, spaces.Dict) and set(space.spaces) == {"obs", "state"}


def wrap_for(model: Any, env: VecEnv) -> VecEnv:
    """Return ``env`` as ``model`` observes it: in a :class:`GlobalStateVecEnv` for a model of the global state.

    Deprecated with :class:`GlobalStateVecEnv`: an env built with the model's ``observation`` needs no wrapper.
    An env that already observes the global state, or a model of another observation space, gets ``env`` itself.
    """
    if observes_global_state(model) and isinstance(env, WildfireVecEnv) and env.config.observation == "features":
        return GlobalStateVecEnv(env)
    return env
