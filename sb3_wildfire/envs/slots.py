"""What every parameter-sharing vector env of the package shares: one SB3 ``VecEnv`` slot per drone.

Slot ``i`` is drone ``i % n_drones`` of forest ``i // n_drones``. :class:`DroneSlotsVecEnv` is the base of both
backends of :func:`~sb3_wildfire.envs.vec_env.make_vec_env`: the batched :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv`
and :class:`~sb3_wildfire.envs.supersuit_vec_env.SuperSuitVecEnv`.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from sb3_wildfire.common.validation import check_seed
from sb3_wildfire.envs.drones import N_ACTIONS

__all__ = ["DroneSlotsVecEnv", "forest_starts_of"]


class DroneSlotsVecEnv(VecEnv):
    """What both backends of :func:`make_vec_env` share: one slot per drone, and SB3's conventions for them.

    Per-slot episode statistics (the return and each reward component's sum, for the ``episode`` and
    ``episode_components`` infos), seeding at the next ``reset()``, ``Monitor`` counted as present, and
    ``get_attr`` and ``env_method`` answered by the vector env itself (its slots share one model).
    A subclass sets ``reward_names``, its env's reward components, before :meth:`_start_slots`, and
    implements :meth:`_drone_masks`.

    ``env_method(name, indices=...)`` returns one result per requested slot. For most methods that is the
    vector env's method called once per slot. A method of :attr:`per_slot_methods` (``action_masks``) already
    answers for every slot at once, one row per slot: it is called once and each requested slot gets its own
    row, so sb3-contrib's ``get_action_masks(env)`` (``np.stack(env.env_method("action_masks"))``) is
    :meth:`action_masks`, ``(num_envs, 8)``, directly or through SB3's vector env wrappers
    (``VecNormalize``, ``VecMonitor``), and ``is_masking_supported(env)`` is true.
    """

    #: The methods whose result has one row per slot (see ``env_method``).
    per_slot_methods: frozenset[str] = frozenset({"action_masks"})
    reward_names: tuple[str, ...]
    _returns: np.ndarray
    _component_sums: np.ndarray
    _t_start: float

    def _start_slots(self, seed: int | None) -> None:
        """Set up the per-slot statistics and the step state (after ``VecEnv.__init__``), and store ``seed``."""
        self._returns = np.zeros(self.num_envs, dtype=np.float64)
        self._component_sums = np.zeros((self.num_envs, len(self.reward_names)), dtype=np.float64)
        self._t_start = time.perf_counter()
        self._actions: np.ndarray | None = None
        self._needs_reset = True
        if seed is not None:
            self.seed(seed)

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Store ``seed`` (``seed + i`` for slot ``i``, as SB3 does) for the next ``reset()``, after checking it.

        ``None`` keeps the env's own generators (SB3's base class would draw a seed from NumPy's global one).
        """
        if check_seed("seed", seed) is None:
            self._seeds = [None] * self.num_envs
            return self._seeds
        return super().seed(seed)

    @property
    def forest_starts(self) -> np.ndarray:
        """The first slot of every forest, in slot order: a forest's slots run to the next one's (a fire is one episode)."""
        return np.arange(0, self.num_envs, self.n_drones, dtype=np.int64)  # type: ignore[attr-defined]

    def _slots(self, indices: VecEnvIndices) -> list[int]:
        slots = list(self._get_indices(indices))
        bad = [i for i in slots if not 0 <= int(i) < self.num_envs]
        if bad:
            raise IndexError(f"slot indices must be in [0, {self.num_envs - 1}], got {bad}")
        return slots

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self, attr_name)
        return [value for _ in self._slots(indices)]

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any
    ) -> list[Any]:
        method = getattr(self, method_name)
        if method_name in self.per_slot_methods:
            rows = method(*method_args, **method_kwargs)
            return [rows[slot] for slot in self._slots(indices)]
        return [method(*method_args, **method_kwargs) for _ in self._slots(indices)]

    def action_masks(self) -> np.ndarray:
        """Return which move each slot's drone may make, ``(num_envs, 8)`` bool, for sb3-contrib's ``MaskablePPO``.

        A move is masked (``False``) when its target cell lies outside the grid (``step`` would clip it).
        Valid after ``reset()`` and after each step; after a fire ends the slots of its forest hold the
        masks of the new fire. Computed when asked: the step itself never computes masks.
        """
        return self._drone_masks().reshape(self.num_envs, N_ACTIONS)

    def _drone_masks(self) -> np.ndarray:
        """Return the action masks of every forest's drones, ``(n_forests, n_drones, 8)`` bool."""
        raise NotImplementedError

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Say which slots are wrapped in ``wrapper_class``: none, but ``Monitor`` counts as present.

        Every slot's last info carries the ``episode`` statistics that ``Monitor`` would write, so
        ``evaluate_policy`` uses them.
        """
        from stable_baselines3.common.monitor import Monitor

        wrapped = isinstance(wrapper_class, type) and issubclass(wrapper_class, Monitor)
        return [wrapped for _ in self._slots(indices)]


def forest_starts_of(venv: VecEnv) -> np.ndarray:
    """Return the first slot of every forest of ``venv`` (under any SB3 wrapper), in slot order.

    A forest's slots run to the next forest's first (the last one's to ``num_envs``): a fire is one forest's
    episode, whatever its team size. An env without ``forest_starts`` has ``n_drones`` slots per forest.
    """
    try:
        return np.asarray(venv.get_attr("forest_starts", [0])[0], dtype=np.int64)
    except AttributeError:
        n_drones = int(venv.get_attr("n_drones", [0])[0])
        return np.arange(0, venv.num_envs, n_drones, dtype=np.int64)
