"""The parameter-sharing ``vec_env_wrapper`` rl-zoo3's YAML names: one slot per drone of each forest."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
from stable_baselines3.common.monitor import Monitor, ResultsWriter
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from sb3_wildfire.envs.simulator import FINAL_INFO_KEYS, REWARD_INFO_KEYS
from sb3_wildfire.envs.vec_env import WildfireVecEnv

__all__ = [
    "LAST_INFO_KEYS",
    "ParameterSharingVecEnv",
    "TeamDones",
    "parameter_sharing",
]


#: The keys of a fire's last info that a monitor file may add as columns (``Monitor``'s ``info_keywords``),
#: with the built-in reward components' (an env's registered components add theirs).
LAST_INFO_KEYS = (*FINAL_INFO_KEYS, *REWARD_INFO_KEYS)


class TeamDones(np.ndarray):
    """The dones of one vector step, whose truth value is the team's when every slot agrees.

    The drones of a forest end their episode together (the fire ends for all of them), so with one forest
    every slot's done is the same, and ``if dones:`` asks whether the fire ended: rl-zoo3's ``enjoy`` asks
    exactly that of its single test env. Where the slots disagree (several forests, one finished), the
    truth value is ambiguous and raises NumPy's ``ValueError``, as for any array. Everything else is a
    plain boolean array.
    """

    def __bool__(self) -> bool:
        if self.size and bool(np.all(self.view(np.ndarray) == self.flat[0])):
            return bool(self.flat[0])
        return bool(self.view(np.ndarray))  # NumPy's own error for an ambiguous array

    def __reduce_ex__(self, protocol: Any) -> Any:
        """Pickle as a plain array: a model that kept its last dones (PPO, A2C) names no class of ours."""
        return self.view(np.ndarray).__reduce_ex__(protocol)


class ParameterSharingVecEnv(WildfireVecEnv):
    """The :class:`WildfireVecEnv` rl-zoo3 gets from :func:`parameter_sharing`, with what its scripts read.

    - ``dones`` are :class:`TeamDones`, so rl-zoo3's ``enjoy`` can ask ``if done`` of one forest's slots.
    - ``render_mode="human"`` (rl-zoo3's ``enjoy`` without ``--no-render``) prints each forest as text, as
      :class:`~sb3_wildfire.envs.gymnasium_env.WildfireJointEnv` does; ``"rgb_array"`` tiles the forests'
      frames (``record_video``, ``push_to_hub``).
    - ``monitor_files`` (one path or ``None`` per forest) get one row per fire, appended in SB3's
      ``Monitor`` format: the team's return ``r`` (the sum of its drones' returns, which is the joint env's
      reward), the fire's length ``l``, the seconds ``t`` since ``monitor_start``, then each of
      ``info_keywords`` read from the fire's last info (e.g. ``("score",)``; see :data:`LAST_INFO_KEYS`).
      These are the rows rl-zoo3's ``Monitor`` wrappers of the joint envs write to the same files.

    :param monitor_files: a monitor file per forest (``None`` for none), whose header is already written
    :param info_keywords: extra columns of the monitor files, read from the final info
    :param monitor_start: the ``time.time()`` the monitor files count ``t`` from (default: now)
    :param kwargs: :class:`WildfireVecEnv`'s arguments
    """

    def __init__(
        self,
        *,
        monitor_files: list[str | None] | None = None,
        info_keywords: tuple[str, ...] = (),
        monitor_start: float | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ) -> None:
        human = render_mode == "human"
        super().__init__(render_mode=None if human else render_mode, **kwargs)
        #: the environment's keyword arguments (``kwargs`` but ``n_envs`` and ``seed``), which evaluations rebuild it from
        self.env_kwargs: dict[str, Any] = {key: value for key, value in kwargs.items() if key not in ("n_envs", "seed")}
        if human:
            self.render_mode = "human"
        files = [None] * self.n_forests if monitor_files is None else list(monitor_files)
        if len(files) != self.n_forests:
            raise ValueError(f"`monitor_files` must have one entry per forest ({self.n_forests}), got {len(files)}")
        last_keys = (*FINAL_INFO_KEYS, *self.sim.reward_info_keys)
        unknown = [key for key in info_keywords if key not in last_keys]
        if unknown:
            raise ValueError(f"`info_keywords` must be keys of a fire's last info {list(last_keys)}, got {unknown}")
        self._info_keywords = tuple(info_keywords)
        self._monitor_start = time.time() if monitor_start is None else float(monitor_start)
        self._writers = [
            None if path is None else ResultsWriter(path, extra_keys=self._info_keywords, override_existing=False)
            for path in files
        ]

    def step_wait(self) -> VecEnvStepReturn:
        observations, rewards, dones, infos = super().step_wait()
        if any(self._writers) and dones.any():
            n_drones = self.n_drones
            for forest in np.flatnonzero(dones[::n_drones]).tolist():
                writer = self._writers[forest]
                if writer is None:
                    continue
                slots = infos[forest * n_drones : (forest + 1) * n_drones]
                row = {
                    "r": round(sum(info["episode"]["r"] for info in slots), 6),
                    "l": slots[0]["episode"]["l"],
                    "t": round(time.time() - self._monitor_start, 6),
                }
                row.update({key: slots[0][key] for key in self._info_keywords})
                writer.write_row(row)
        return observations, rewards, dones.view(TeamDones), infos

    def render(self, mode: str | None = None) -> np.ndarray | None:
        if self.render_mode == "human" and mode in (None, "human"):
            for forest in range(self.n_forests):
                print(self.sim.text(forest))
            return None
        return super().render(mode)

    def close(self) -> None:
        for writer in self._writers:
            if writer is not None:
                writer.close()
        self._writers = [None] * self.n_forests
        super().close()


def parameter_sharing(venv: VecEnv, seed: int | None = None) -> ParameterSharingVecEnv:
    """Turn rl-zoo3's vector env into the parameter-sharing one (an rl-zoo3 ``vec_env_wrapper``).

    A vector env of ``n`` :class:`WildfireJointEnv` becomes a :class:`ParameterSharingVecEnv` of ``n``
    forests with the same environment keyword arguments and render mode, one slot per drone. Where
    rl-zoo3 wrapped a joint env in a ``Monitor`` writing a file, that forest's fires are written to the
    same file (with the ``Monitor``'s ``info_keywords``).

    The joint envs are closed and not used again. The first reset uses ``seed``, or else the seed rl-zoo3
    gave the joint envs (so its evaluation env is seeded too); a model built on the env re-seeds it.
    """
    if not isinstance(venv, VecEnv):
        raise TypeError(f"`venv` must be a VecEnv, got {type(venv).__name__}")
    try:
        (env_kwargs,) = venv.get_attr("env_kwargs", [0])
    except AttributeError:
        env_kwargs = None
    if not isinstance(env_kwargs, dict):
        raise TypeError("parameter_sharing() wraps vector envs of sb3_wildfire/Wildfire-v0 (WildfireJointEnv)")
    n_forests = venv.num_envs
    if seed is None:  # rl-zoo3's make_vec_env(seed=...) left its seed for the first reset
        seed = getattr(venv, "_seeds", [None])[0]
    (render_mode,) = venv.get_attr("render_mode", [0])
    monitor_files: list[str | None] = [None] * n_forests
    info_keywords: tuple[str, ...] = ()
    monitor_start = None
    for forest, wrapped in enumerate(venv.env_is_wrapped(Monitor)):
        if wrapped:
            (writer,) = venv.get_attr("results_writer", [forest])
            if writer is not None:
                monitor_files[forest] = writer.file_handler.name
                (keywords,) = venv.get_attr("info_keywords", [forest])
                (monitor_start,) = venv.get_attr("t_start", [forest])
                info_keywords = tuple(keywords)
    venv.close()  # the Monitors' files are closed with their header; the forests' rows are appended
    return ParameterSharingVecEnv(
        n_envs=n_forests,
        seed=seed,
        render_mode=render_mode,
        monitor_files=monitor_files,
        info_keywords=info_keywords,
        monitor_start=monitor_start,
        **env_kwargs,
    )
