"""rl-zoo3's scripts run as ``python -m`` would, run folders read through the safe loaders."""

from __future__ import annotations

from collections import OrderedDict
from importlib import resources
from pathlib import Path
from typing import Any

from stable_baselines3.common.vec_env import VecEnv

from sb3_wildfire.runs.model_files import ModelFileError, safe_custom_objects

__all__ = [
    "RUN_FOLDER_SCRIPTS",
    "SCRIPTS",
    "UnsafeRunFolderError",
    "config_file",
    "main",
]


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
    - the models of rl-zoo3's ``ALGOS`` load through :func:`sb3_wildfire.runs.model_files.safe_custom_objects` (the
      checks and the restricted unpickler of :func:`~sb3_wildfire.runs.model_files.load_model`), so SB3 unpickles nothing;
    - ``VecNormalize.load``, which unpickles ``vecnormalize.pkl``, is refused (our env needs no normalization).

    A file that fails raises :class:`UnsafeRunFolderError` or :class:`~sb3_wildfire.runs.model_files.ModelFileError`.
    """
    import yaml
    from rl_zoo3 import utils
    from stable_baselines3.common.vec_env import VecNormalize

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


def config_file(name: str, paper: bool = False) -> Path:
    """Return the path of the shipped rl-zoo3 hyperparameter file ``NAME.yml`` (``zoo_configs/`` of the repository).

    The files are package data, so ``--conf-file`` works from an install as from a clone.

    :param name: the file's name without ``.yml``, rl-zoo3's ``--algo`` name (``dqn``, ``ppo_lstm``, ``guided-dqn``)
    :param paper: the paper's settings (``zoo_configs/paper/``) instead of the tuned preset
    """
    folder = resources.files("sb3_wildfire.zoo_configs")
    folder = folder / "paper" if paper else folder
    names = sorted(entry.name[: -len(".yml")] for entry in folder.iterdir() if entry.name.endswith(".yml"))
    if name not in names:
        raise ValueError(f"`name` must be one of {names}{' (paper=True)' if paper else ''}, got {name!r}")
    return Path(str(folder / f"{name}.yml"))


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
    _load_safely()
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    except (UnsafeRunFolderError, ModelFileError) as error:
        raise SystemExit(f"python -m sb3_wildfire.zoo {script}: error: {error}") from None
