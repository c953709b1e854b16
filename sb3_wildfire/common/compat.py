"""Modules that moved: their old paths keep working, with a ``DeprecationWarning`` naming the new one.

Files saved by earlier versions (models, pickled envs) name classes by module path; those names resolve
through the aliases below, and the ones saved files carry resolve without a warning. :data:`MOVED_MODULES` is
the one table of old module paths; one import hook (:class:`MovedModuleFinder`, installed by ``import
sb3_wildfire``) serves them all, as PettingZoo serves its deprecated names, with no file per old name.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.machinery
import sys
import types
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "MOVED_MODULES",
    "MOVED_NAMES",
    "MovedModule",
    "MovedModuleFinder",
    "install_moved_modules",
    "moved_module",
    "moved_name",
    "resolve_moved",
]


@dataclass(frozen=True)
class MovedModule:
    """Where the names of an old module live now.

    :param new: the module that holds its names now
    :param renamed: names that moved elsewhere or changed meaning: ``{old_name: (module, new_name)}``
    :param silent: names that saved files refer to, resolved without a warning
    :param since: the version that moved it
    """

    new: str
    renamed: Mapping[str, tuple[str, str]] = field(default_factory=dict)
    silent: frozenset[str] = frozenset()
    since: str = "0.2"


#: Every module path of an earlier version that moved, by old path (version 0.1 kept the model at the top).
MOVED_MODULES: dict[str, MovedModule] = {
    # 0.1's ``raw_env`` here was the ``ParallelEnv`` class; it still is (saved envs name it), while
    # sb3_wildfire.wildfire_v0.raw_env follows PettingZoo's convention, the unwrapped AEC env
    "sb3_wildfire.wildfire": MovedModule(
        "sb3_wildfire.envs.pettingzoo_env",
        renamed={
            "raw_env": ("sb3_wildfire.envs.pettingzoo_env", "WildfireParallelEnv"),
            "drone_observation_space": ("sb3_wildfire.envs.spaces", "drone_observation_space"),
            "state_space": ("sb3_wildfire.envs.spaces", "state_space"),
        },
        silent=frozenset({"raw_env"}),
    ),
    # models of 0.1 (the shipped MADQN among them) name sb3_wildfire.policies.ScaledObservation
    "sb3_wildfire.policies": MovedModule(
        "sb3_wildfire.algos.presets",
        renamed={"ScaledObservation": ("sb3_wildfire.algos.torch_layers", "ScaledObservation")},
        silent=frozenset({"ScaledObservation"}),
    ),
    "sb3_wildfire.config": MovedModule("sb3_wildfire.envs.config", silent=frozenset({"WildfireConfig"})),
    "sb3_wildfire.drones": MovedModule("sb3_wildfire.envs.drones", silent=frozenset({"Drones"})),
    "sb3_wildfire.forest": MovedModule("sb3_wildfire.envs.forest", silent=frozenset({"Forest"})),
    "sb3_wildfire.simulator": MovedModule(
        "sb3_wildfire.envs.simulator", silent=frozenset({"StepResult", "WildfireSimulator"})
    ),
    "sb3_wildfire.vec_env": MovedModule("sb3_wildfire.envs.vec_env", silent=frozenset({"WildfireVecEnv"})),
    "sb3_wildfire.gym_env": MovedModule("sb3_wildfire.envs.gymnasium_env", silent=frozenset({"WildfireJointEnv"})),
    "sb3_wildfire.render": MovedModule("sb3_wildfire.envs.render"),
    "sb3_wildfire.common.guidance": MovedModule("sb3_wildfire.guidance.config", since="0.3"),
    # version 0.3 put the flat modules of the package into one subpackage per layer
    "sb3_wildfire.hyperparams": MovedModule("sb3_wildfire.algos.presets", since="0.3"),
    # models and run folders of 0.2 name sb3_wildfire.torch_layers.ScaledObservation
    "sb3_wildfire.torch_layers": MovedModule(
        "sb3_wildfire.algos.torch_layers", silent=frozenset({"ScaledObservation"}), since="0.3"
    ),
    # MAPPO's and ARS's model files name their policy and extractor classes
    "sb3_wildfire.mappo": MovedModule(
        "sb3_wildfire.algos.mappo",
        silent=frozenset({"CentralCriticPolicy", "DictEntry", "StateCNN", "StateFlatten"}),
        since="0.3",
    ),
    "sb3_wildfire.ars": MovedModule("sb3_wildfire.algos.ars", silent=frozenset({"ARS"}), since="0.3"),
    "sb3_wildfire.baselines": MovedModule("sb3_wildfire.evaluation.baselines", since="0.3"),
    "sb3_wildfire.planner": MovedModule("sb3_wildfire.evaluation.planner", since="0.3"),
    "sb3_wildfire.episodes": MovedModule("sb3_wildfire.evaluation.episodes", since="0.3"),
    "sb3_wildfire.train": MovedModule(
        "sb3_wildfire.runs.train",
        renamed={
            # the names of version 0.1, which sb3_wildfire.train imported from elsewhere
            "ALGORITHMS": ("sb3_wildfire.algos", "ALGO_NAMES"),
            "load_model": ("sb3_wildfire.runs.model_files", "load_model"),
            "ModelFileError": ("sb3_wildfire.runs.model_files", "ModelFileError"),
            "DEFAULT_HYPERPARAMS": ("sb3_wildfire.algos.presets", "DEFAULT_HYPERPARAMS"),
            "QRDQN_N_QUANTILES": ("sb3_wildfire.algos.presets", "QRDQN_N_QUANTILES"),
            "default_hyperparams": ("sb3_wildfire.algos.presets", "default_hyperparams"),
            "save_checkpoint": ("sb3_wildfire.runs", "save_checkpoint"),
        },
        since="0.3",
    ),
    "sb3_wildfire.model_files": MovedModule("sb3_wildfire.runs.model_files", since="0.3"),
    "sb3_wildfire.pretrained": MovedModule("sb3_wildfire.runs.pretrained", since="0.3"),
    "sb3_wildfire.torchrl": MovedModule("sb3_wildfire.envs.torchrl_env", since="0.3"),
    # the BenchMARL YAML of 0.2 names sb3_wildfire.benchmarl.WildfireTask
    "sb3_wildfire.benchmarl": MovedModule("sb3_wildfire.envs.benchmarl_task", silent=frozenset({"WildfireTask"}), since="0.3"),
    # the figures, split by job: the sweeps' in experiments.figures, a run's learning curves in experiments.curves
    "sb3_wildfire.experiments.plots": MovedModule(
        "sb3_wildfire.experiments.figures",
        renamed={
            name: ("sb3_wildfire.experiments.curves", name)
            for name in ("COMPARE_AXES", "compare_curves", "fire_series", "plot_compare", "plot_curves", "run_folders")
        },
        since="0.3",
    ),
}

#: Names that left a module which is still there: ``{module: {name: module that holds it now}}``, served by
#: :func:`moved_name` from the module's ``__getattr__`` with a ``DeprecationWarning``.
MOVED_NAMES: dict[str, dict[str, str]] = {
    # version 0.2's model-file reader lived in sb3_wildfire.algos
    "sb3_wildfire.algos": dict.fromkeys(
        (
            "ModelFileError", "MODEL_ENTRIES", "MAX_INFLATION", "MAX_SPACE_SIZE", "algo_of_model_file", "load_model",
            "safe_custom_objects",
        ),
        "sb3_wildfire.runs.model_files",
    ),
}  # fmt: skip


def moved_name(module: str, name: str) -> Any:
    """Return ``name`` of ``module`` from where :data:`MOVED_NAMES` says it lives now, with a ``DeprecationWarning``.

    ``AttributeError`` when the table does not list it, as a module ``__getattr__`` must raise.
    """
    new = MOVED_NAMES.get(module, {}).get(name)
    if new is None:
        raise AttributeError(f"module {module!r} has no attribute {name!r}")
    warnings.warn(f"{module}.{name} is deprecated: import it from {new}", DeprecationWarning, stacklevel=3)
    return getattr(importlib.import_module(new), name)


def resolve_moved(module: str, name: str) -> tuple[str, str]:
    """Return where ``module.name``, as a saved file names it, lives now (``(module, name)`` if it did not move).

    Follows :data:`MOVED_MODULES` (an old path may have moved twice), so that the safe unpickler, whose
    allow-list names the current modules, accepts a file naming an old one.
    """
    for _ in range(len(MOVED_MODULES) + 1):
        moved = MOVED_MODULES.get(module)
        if moved is None:
            return module, name
        module, name = moved.renamed.get(name, (moved.new, name))
    raise RuntimeError(f"MOVED_MODULES loops at {module!r}")  # pragma: no cover


class MovedModuleFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """The import hook of :data:`MOVED_MODULES`: ``import`` of an old path gives an alias module of the new one."""

    def find_spec(
        self, fullname: str, path: Sequence[str] | None = None, target: types.ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if fullname not in MOVED_MODULES:
            return None
        return importlib.machinery.ModuleSpec(fullname, self, origin=f"alias of {MOVED_MODULES[fullname].new}")

    def create_module(self, spec: importlib.machinery.ModuleSpec) -> types.ModuleType | None:
        return None  # the default module object

    def exec_module(self, module: types.ModuleType) -> None:
        moved = MOVED_MODULES[module.__name__]
        module.__doc__ = f"Deprecated alias of :mod:`{moved.new}` (moved in version {moved.since})."
        getattr_, dir_, names = moved_module(module.__name__, moved.new, renamed=moved.renamed, silent=moved.silent)
        module.__getattr__ = getattr_  # type: ignore[method-assign]
        module.__dir__ = dir_  # type: ignore[method-assign]
        module.__all__ = names  # type: ignore[attr-defined]


def install_moved_modules() -> None:
    """Put :class:`MovedModuleFinder` on ``sys.meta_path`` (once)."""
    if not any(isinstance(finder, MovedModuleFinder) for finder in sys.meta_path):
        sys.meta_path.append(MovedModuleFinder())


def moved_module(
    old: str, new: str, *, renamed: Mapping[str, tuple[str, str]] | None = None, silent: frozenset[str] = frozenset()
) -> tuple[Callable[[str], Any], Callable[[], list[str]], list[str]]:
    """Return the ``__getattr__``, ``__dir__`` and ``__all__`` of the alias module ``old``, whose names now live in ``new``.

    ``__all__`` is the new module's ``__all__`` and the ``renamed`` names, so ``from old import *`` keeps
    importing what it did (with a warning per name).

    :param old: the old module path
    :param new: the module that holds the names now
    :param renamed: names that moved elsewhere or changed meaning: ``{old_name: (module, new_name)}``
    :param silent: names that saved files refer to, resolved without a warning (a user who loads an old
        file has nothing to change)
    """
    renamed = dict(renamed or {})

    def __getattr__(name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        module, target = renamed.get(name, (new, name))
        try:
            value = getattr(importlib.import_module(module), target)
        except AttributeError:
            raise AttributeError(f"module {old!r} has no attribute {name!r} (it moved to {new!r})") from None
        if name not in silent:
            warnings.warn(f"{old}.{name} is deprecated: import {target} from {module}", DeprecationWarning, stacklevel=2)
        return value

    names = sorted({*getattr(importlib.import_module(new), "__all__", ()), *renamed})

    def __dir__() -> list[str]:
        return names

    return __getattr__, __dir__, list(names)
