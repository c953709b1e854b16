"""rl-zoo3 glue: the parameter-sharing ``vec_env_wrapper``, MADQN hyperparameter samplers, and rl-zoo3's scripts.

``python -m rl_zoo3.train --algo dqn --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo
--conf-file zoo_configs/dqn.yml`` trains the shared MADQN with our tuned preset (``zoo_configs/paper/``
holds the paper's settings): the YAML's ``vec_env_wrapper`` is :func:`parameter_sharing`, which replaces
rl-zoo3's vector env of ``n_envs`` joint-control forests by a :class:`ParameterSharingVecEnv` of
``n_envs`` forests, one slot per drone.

What rl-zoo3's numbers then mean:

- ``n_envs`` (YAML) is the number of forests; the model sees ``n_envs * n_drones`` slots.
- ``n_timesteps`` (YAML) and ``-n`` count SB3 timesteps: one per drone per step.
- ``--eval-freq`` and ``--save-freq`` are divided by ``n_envs`` by rl-zoo3 and counted in vector steps,
  so they count *forest-steps*: ``--eval-freq 10000`` evaluates every 10,000 / ``n_envs`` vector steps,
  that is every 10,000 * ``n_drones`` timesteps.
- ``--eval-episodes K`` counts drones' episodes (SB3's ``evaluate_policy``); with rl-zoo3's single
  evaluation forest that is ``K / n_drones`` fires, so use a multiple of ``n_drones``. The reported reward
  is a drone's return. For the score over whole fires use ``sb3-wildfire evaluate`` on the saved model.
- The monitor files (``0.monitor.csv``, ...) hold one row per fire of each training forest: the team's
  return, the fire's length and, with the YAML's ``monitor_kwargs``, its score and burned fraction.

rl-zoo3's other scripts, on a run's folder:

- ``python -m rl_zoo3.enjoy --algo dqn --env sb3_wildfire/Wildfire-v0 --gym-packages sb3_wildfire.zoo -f
  logs`` plays the model on one forest (``--n-envs`` forests), printing each forest as text unless
  ``--no-render``; its "Episode Reward" is drone 0's return (rl-zoo3 reads the first slot).
- ``record_video`` and ``push_to_hub`` have no ``--gym-packages`` option, so run them through this
  module, which registers the env (and ``guided-dqn``) and then runs rl-zoo3's own script (``enjoy`` too:
  ``python -m sb3_wildfire.zoo enjoy ...``). rl-zoo3 reads a run folder's ``config.yml`` and ``args.yml``
  with ``yaml.UnsafeLoader`` and its model with ``DQN.load``, which run code a crafted folder holds; this
  module runs these three scripts with a loader of plain data and with
  :func:`~sb3_wildfire.model_files.load_model`'s checks instead, and refuses a folder that fails them in one line:
  ``python -m sb3_wildfire.zoo record_video --algo dqn --env sb3_wildfire/Wildfire-v0 -f logs -n 500``
  writes ``logs/dqn/<run>/videos/*.mp4`` (the ``zoo`` extra installs moviepy); ``python -m
  sb3_wildfire.zoo push_to_hub ... -orga ORG`` evaluates, records, writes rl-zoo3's model card and uploads.

Importing this module also makes rl-zoo3's ``--optimize`` sample DQN and QR-DQN hyperparameters around
the tuned preset with :func:`sb3_wildfire.hyperparams.sample_tuned_madqn_params` (merged over the YAML,
network and observation scaling kept) instead of rl-zoo3's samplers, which replace ``net_arch``; this
applies to the whole process that imported it. The paper's own search is ``sb3-wildfire tune --preset paper``.

Heuristic guidance (:mod:`sb3_wildfire.guidance`): importing this module also registers ``guided-dqn``
(:class:`~sb3_wildfire.guidance.GuidedDQN`, whose guidance keywords the YAML carries as any algorithm
keyword) in rl-zoo3's ``ALGOS``, and :func:`~sb3_wildfire.hyperparams.sample_guided_madqn_params` as its
``--optimize`` sampler. rl-zoo3's command reads its ``--algo`` choices before it imports
``--gym-packages``, so run it through this module, which registers first::

    python -m sb3_wildfire.zoo train --algo guided-dqn --env sb3_wildfire/Wildfire-v0 \
        --gym-packages sb3_wildfire.zoo --conf-file zoo_configs/guided-dqn.yml
"""

from __future__ import annotations

import time
from collections import OrderedDict
from typing import Any

import numpy as np
from stable_baselines3.common.monitor import Monitor, ResultsWriter
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from sb3_wildfire.envs.simulator import FINAL_INFO_KEYS, REWARD_INFO_KEYS
from sb3_wildfire.envs.vec_env import WildfireVecEnv
from sb3_wildfire.hyperparams import sample_guided_madqn_params, sample_tuned_madqn_params

__all__ = ["SCRIPTS", "ParameterSharingVecEnv", "TeamDones", "main", "parameter_sharing"]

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


def _register_sampler() -> None:
    try:
        from rl_zoo3 import hyperparams_opt, utils
    except ImportError:  # rl-zoo3 is optional
        return
    from sb3_wildfire.guidance import GuidedDQN

    hyperparams_opt.HYPERPARAMS_SAMPLER["dqn"] = sample_tuned_madqn_params
    hyperparams_opt.HYPERPARAMS_SAMPLER["qrdqn"] = sample_tuned_madqn_params
    hyperparams_opt.HYPERPARAMS_SAMPLER["guided-dqn"] = sample_guided_madqn_params
    utils.ALGOS["guided-dqn"] = GuidedDQN  # the dict rl_zoo3.train reads its --algo choices from


_register_sampler()

#: rl-zoo3's scripts that ``python -m sb3_wildfire.zoo SCRIPT`` runs, by the module that holds each.
SCRIPTS = {
    "train": "rl_zoo3.train",
    "enjoy": "rl_zoo3.enjoy",
    "record_video": "rl_zoo3.record_video",
    "push_to_hub": "rl_zoo3.push_to_hub",
    "all_plots": "rl_zoo3.plots.all_plots",
}


def _restore_generate_metadata() -> None:
    """Give ``huggingface_sb3`` back the ``generate_metadata`` that rl-zoo3 2.9's ``push_to_hub`` imports.

    sb3-team-hf-integration 3.x (``huggingface_sb3``, the only release rl-zoo3 2.9 accepts) renamed it
    ``_generate_metadata``, with the same arguments, so rl-zoo3's script fails on its imports. The alias is
    added only where the name is missing.
    """
    import importlib

    module = importlib.import_module("huggingface_sb3.push_to_hub")  # the package exports a function of that name
    if not hasattr(module, "generate_metadata") and hasattr(module, "_generate_metadata"):
        module.generate_metadata = module._generate_metadata  # type: ignore[attr-defined]


#: The scripts that read a run folder someone else may have written; :func:`main` runs them with :func:`_load_safely`.
RUN_FOLDER_SCRIPTS = ("enjoy", "record_video", "push_to_hub")
#: The YAML tags rl-zoo3 writes in a run's ``config.yml`` and ``args.yml`` (``yaml.dump`` of an ``OrderedDict``
#: holding tuples); every other tag is refused.
_ZOO_YAML_TAGS = ("tag:yaml.org,2002:python/object/apply:collections.OrderedDict", "tag:yaml.org,2002:python/tuple")
#: The keys of ``config.yml`` whose values rl-zoo3 imports and calls (wrapper and callback classes).
_IMPORTED_KEYS = ("env_wrapper", "vec_env_wrapper", "callback")


class UnsafeRunFolderError(ValueError):
    """A run folder file that rl-zoo3 would turn into code: a foreign YAML tag, an import, an ``eval``, a pickle."""


def _imported_names(value: Any) -> list[Any]:
    """Return the names rl-zoo3 imports for a wrapper or callback entry (a name, ``{name: kwargs}`` or a list)."""
    if value is None:
        return []
    if isinstance(value, dict):
        return list(value)
    if isinstance(value, list):
        return [name for item in value for name in (item if isinstance(item, dict) else [item])]
    return [value]


def _zoo_yaml_loader() -> type:
    """Return a YAML loader that builds plain data and the two tags rl-zoo3 writes, then checks the document.

    It stands in for ``yaml.UnsafeLoader`` in rl-zoo3's scripts. A document that is a mapping may not name
    wrappers or callbacks outside this package (rl-zoo3 imports and calls them), nor give ``normalize`` as a
    string (rl-zoo3 passes it to ``eval``).
    """
    import yaml

    class ZooLoader(yaml.SafeLoader):
        def construct_undefined(self, node: yaml.Node) -> Any:
            raise UnsafeRunFolderError(
                f"refusing to read {self.name!r}: YAML tag {node.tag!r} builds a Python object "
                "(rl-zoo3's files hold plain data, OrderedDicts and tuples only)"
            )

        def get_single_data(self) -> Any:
            data = super().get_single_data()
            if isinstance(data, dict):
                for key in _IMPORTED_KEYS:
                    for name in _imported_names(data.get(key)):
                        if not (isinstance(name, str) and name.startswith("sb3_wildfire.")):
                            raise UnsafeRunFolderError(
                                f"refusing to read {self.name!r}: its {key} {name!r} would be imported and run "
                                "(only names in sb3_wildfire are allowed)"
                            )
                if isinstance(data.get("normalize"), str):
                    raise UnsafeRunFolderError(
                        f"refusing to read {self.name!r}: its normalize {data['normalize']!r} would be run by eval()"
                    )
            return data

    def ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> OrderedDict[Any, Any]:
        if not isinstance(node, yaml.SequenceNode) or len(node.value) != 1:
            raise UnsafeRunFolderError(f"refusing to read {loader.name!r}: an OrderedDict that rl-zoo3 does not write")
        return OrderedDict(loader.construct_sequence(node.value[0], deep=True))  # as rl-zoo3 wrote it (its card prints it)

    def python_tuple(loader: yaml.SafeLoader, node: yaml.Node) -> tuple[Any, ...]:
        if not isinstance(node, yaml.SequenceNode):
            raise UnsafeRunFolderError(f"refusing to read {loader.name!r}: a tuple that is not a sequence")
        return tuple(loader.construct_sequence(node, deep=True))

    ordered, tuple_tag = _ZOO_YAML_TAGS
    ZooLoader.add_constructor(ordered, ordered_dict)
    ZooLoader.add_constructor(tuple_tag, python_tuple)
    ZooLoader.add_constructor(None, ZooLoader.construct_undefined)  # every other tag
    return ZooLoader


def _load_safely() -> None:
    """Make this process's rl-zoo3 read run folders without running code from them.

    - ``yaml.UnsafeLoader``, with which rl-zoo3 reads ``config.yml`` and ``args.yml``, becomes
      :func:`_zoo_yaml_loader`'s loader;
    - the models of rl-zoo3's ``ALGOS`` load through :func:`sb3_wildfire.model_files.safe_custom_objects` (the
      checks and the restricted unpickler of :func:`~sb3_wildfire.model_files.load_model`), so SB3 unpickles nothing;
    - ``VecNormalize.load``, which unpickles ``vecnormalize.pkl``, is refused (our env needs no normalization).

    A file that fails raises :class:`UnsafeRunFolderError` or :class:`~sb3_wildfire.model_files.ModelFileError`.
    """
    import yaml
    from rl_zoo3 import utils
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_wildfire.model_files import safe_custom_objects

    yaml.UnsafeLoader = _zoo_yaml_loader()  # type: ignore[misc]

    def refuse_statistics(cls: type, load_path: str, venv: VecEnv) -> VecNormalize:
        raise UnsafeRunFolderError(
            f"refusing to read {load_path!r}: VecNormalize statistics are a pickle, which can run code "
            "(sb3-wildfire's runs do not normalize: drop `normalize` from config.yml)"
        )

    VecNormalize.load = classmethod(refuse_statistics)  # type: ignore[assignment, method-assign]
    for name, algo in list(utils.ALGOS.items()):

        def load(cls: type, path: Any, *args: Any, _load: Any = algo.load, **kwargs: Any) -> Any:
            custom_objects = {**safe_custom_objects(path), **(kwargs.pop("custom_objects", None) or {})}
            return _load(path, *args, custom_objects=custom_objects, **kwargs)

        utils.ALGOS[name] = type(algo.__name__, (algo,), {"load": classmethod(load), "__module__": algo.__module__})


def main(argv: list[str] | None = None) -> None:
    """Run one of rl-zoo3's :data:`SCRIPTS` as ``python -m`` would, with the env and ``guided-dqn`` registered.

    ``argv`` is ``[SCRIPT, *its arguments]`` (default: the command line). Without a script name the
    arguments are ``train``'s, as in earlier versions (``python -m sb3_wildfire.zoo --algo guided-dqn ...``).
    """
    import runpy
    import sys

    args = sys.argv[1:] if argv is None else list(argv)
    script = args.pop(0) if args and args[0] in SCRIPTS else "train"
    if args and not args[0].startswith("-"):
        raise SystemExit(f"python -m sb3_wildfire.zoo: unknown script {args[0]!r}, choose from {sorted(SCRIPTS)}")
    module = SCRIPTS[script]
    if script == "push_to_hub":
        _restore_generate_metadata()
    sys.argv = [module, *args]
    if script not in RUN_FOLDER_SCRIPTS:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
        return
    from sb3_wildfire.model_files import ModelFileError

    _load_safely()
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    except (UnsafeRunFolderError, ModelFileError) as error:
        raise SystemExit(f"python -m sb3_wildfire.zoo {script}: error: {error}") from None


if __name__ == "__main__":
    main()
