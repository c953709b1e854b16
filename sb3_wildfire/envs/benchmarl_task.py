"""The wildfire as a BenchMARL task: :class:`WildfireTask` runs BenchMARL's algorithms on the batched TorchRL env.

BenchMARL's extension point is a ``Task`` enum and its ``TaskClass`` (as its own VMAS and PettingZoo tasks
are): :class:`WildfireClass` builds :class:`~sb3_wildfire.envs.torchrl_env.WildfireTorchRLEnv` with BenchMARL's number of
envs as its number of forests, and reads the task's config (the env's keywords) from the YAML shipped with the
package (:data:`TASK_CONFIG`)::

    from benchmarl.algorithms import QmixConfig
    from benchmarl.experiment import Experiment, ExperimentConfig
    from benchmarl.models import MlpConfig

    from sb3_wildfire.envs.benchmarl_task import WildfireTask

    experiment = Experiment(
        task=WildfireTask.WILDFIRE.get_from_yaml(),
        algorithm_config=QmixConfig.get_from_yaml(),
        model_config=MlpConfig.get_from_yaml(),
        critic_model_config=MlpConfig.get_from_yaml(),
        seed=0,
        config=ExperimentConfig.get_from_yaml(),
    )
    experiment.run()

It needs BenchMARL: ``pip install "sb3-wildfire[benchmarl]"``.
"""

from __future__ import annotations

import copy
import warnings
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

from sb3_wildfire.common.extras import MissingExtraError

try:
    import torch
    import yaml
    from benchmarl.environments.common import Task, TaskClass
    from torchrl.data import Composite, TensorSpec
    from torchrl.envs import EnvBase, ObservationNorm, ObservationTransform, PermuteTransform, Transform

    # TorchRL's own helpers of its ObservationTransforms (Resize's, PermuteTransform's): private, pinned below 0.12
    from torchrl.envs.transforms.transforms import _apply_to_composite, _set_missing_tolerance
except ImportError as error:  # pragma: no cover - the extra is installed in the tests
    raise MissingExtraError(
        "sb3_wildfire.envs.benchmarl_task needs BenchMARL: pip install 'sb3-wildfire[benchmarl]'"
    ) from error

from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.observations import observation_scale
from sb3_wildfire.envs.scenarios import scenario_kwargs
from sb3_wildfire.envs.spaces import check_state_format, state_space
from sb3_wildfire.envs.torchrl_env import GROUP, WildfireTorchRLEnv

__all__ = [
    "TASK_CONFIG",
    "TASK_OPTIONS",
    "ChannelsLast",
    "PooledState",
    "WildfireClass",
    "WildfireTask",
    "observation_transforms",
    "state_transforms",
    "task_config",
]

#: The YAML of :attr:`WildfireTask.WILDFIRE`'s config, shipped with the package.
TASK_CONFIG = resources.files("sb3_wildfire") / "data" / "benchmarl" / "task" / "wildfire" / "wildfire.yaml"
#: The keywords of a task's config that are the env's, not the model's (:class:`~sb3_wildfire.envs.config.WildfireConfig`).
_ENV_KEYWORDS = ("scenario", "state_format")
#: The keywords of a task's config that are the task's own, with their defaults: what the learner sees of the env
#: (:class:`WildfireClass`). Each default shows the env as it is.
TASK_OPTIONS: dict[str, Any] = {
    "observation_scale": None,
    "action_mask": True,
    "state_scale": None,
    "state_size": None,
    "channels_last": False,
}
#: The entry of a ``Dict`` observation that holds the drone's paper features, by the observation's keys.
_FEATURE_ENTRIES = ("features", "obs")


def _model_config(config: dict[str, Any]) -> WildfireConfig:
    """Return the model's parameters that a task's ``config`` gives."""
    model = {key: value for key, value in config.items() if key not in (*_ENV_KEYWORDS, *TASK_OPTIONS)}
    return WildfireConfig(**scenario_kwargs(config.get("scenario"), model))


def _entries(config: WildfireConfig) -> dict[tuple[str, ...], Any]:
    """Return the Box of each entry of the drones' observation, by its key in the env's tensordict."""
    space = config.observation_entry.space_for(config)
    if not hasattr(space, "spaces"):
        return {(GROUP, "observation"): space}
    return {(GROUP, "observation", key): box for key, box in space.spaces.items()}


def _feature_key(scale: Any, config: WildfireConfig) -> tuple[str, ...]:
    """Return the key of the drone's features in the env's tensordict: a flat observation, or a ``Dict``'s features entry."""
    entries = _entries(config)
    flat = [key for key, box in entries.items() if len(box.shape or ()) == 1 and (len(key) == 2 or key[2] in _FEATURE_ENTRIES)]
    if not flat:
        names = [key[-1] if len(key) == 3 else f"a {tuple(box.shape)} Box" for key, box in entries.items()]
        raise ValueError(
            f"`observation_scale` scales the drone's features, and the observation {config.observation!r} has none "
            f"(its entries: {names}): it must be null there, got {scale!r}"
        )
    return flat[0]


def _image_keys(config: WildfireConfig) -> list[tuple[str, ...]]:
    """Return the keys of the ``(planes, H, W)`` entries of the drones' observation (a map observation's ``"map"``)."""
    return [key for key, box in _entries(config).items() if len(box.shape or ()) == 3]


def _check_scale(scale: Any, config: WildfireConfig) -> list[float] | None:
    """Return the factors of ``observation_scale`` (``None``, ``"grid"`` or one factor per feature), or raise."""
    if scale is None:
        return None
    _feature_key(scale, config)
    if scale == "grid":
        return observation_scale(config.grid_size, config)
    n_features = len(observation_scale(config.grid_size, config))
    if (
        not isinstance(scale, list | tuple)
        or len(scale) != n_features
        or not all(isinstance(factor, int | float) and not isinstance(factor, bool) for factor in scale)
    ):
        raise ValueError(
            f"`observation_scale` must be null, 'grid' or a list of {n_features} factors (one per feature), got {scale!r}"
        )
    return [float(factor) for factor in scale]


def task_config(config: dict[str, Any]) -> dict[str, Any]:
    """Return ``config`` (a task's keywords) after checking it, or raise naming the bad keyword.

    ``scenario`` and ``state_format`` are :class:`~sb3_wildfire.envs.torchrl_env.WildfireTorchRLEnv`'s;
    ``observation_scale``, ``action_mask``, ``state_scale``, ``state_size`` and ``channels_last`` are the task's
    (:data:`TASK_OPTIONS`: what the learner sees, see :class:`WildfireClass`); every other keyword is the model's,
    validated by
    :class:`~sb3_wildfire.envs.config.WildfireConfig`.

    :param config: the keywords, as a task's YAML holds them
    """
    if not isinstance(config, dict):
        raise TypeError(f"a wildfire task's config must be a dict of env keywords, got {config!r}")
    state_format = check_state_format(config.get("state_format", "grid"))
    model = _model_config(config).require_drones()
    _check_scale(config.get("observation_scale"), model)
    for flag in ("action_mask", "channels_last"):
        if not isinstance(config.get(flag, TASK_OPTIONS[flag]), bool):
            raise ValueError(f"`{flag}` must be true or false, got {config[flag]!r}")
    if config.get("channels_last") and not _image_keys(model) and state_format != "grid":
        warnings.warn(
            f"`channels_last` is true, but the observation {model.observation!r} has no (planes, H, W) entry and the "
            f"state is {state_format!r}: nothing is laid out",
            UserWarning,
            stacklevel=2,
        )
    if config.get("state_scale") not in (None, "unit"):
        raise ValueError(f"`state_scale` must be null or 'unit', got {config['state_scale']!r}")
    size = config.get("state_size")
    if size is not None:
        if isinstance(size, bool) or not isinstance(size, int) or size < 1 or model.grid_size % size:
            divisors = [n for n in range(1, model.grid_size + 1) if model.grid_size % n == 0]
            raise ValueError(
                f"`state_size` must be null or a divisor of the grid size {model.grid_size} ({divisors}), got {size!r}"
            )
        if state_format != "grid":
            raise ValueError(f"`state_size` pools the state's planes, so `state_format` must be 'grid', got {state_format!r}")
    return dict(config)


def observation_transforms(config: dict[str, Any], device: Any = "cpu") -> list[Transform]:
    """Return the transforms of what each drone observes that a task config asks: those its policy reads behind.

    An ``ObservationNorm`` of ``observation_scale`` on the drone's features (``("drone", "observation")``, or a
    ``Dict`` observation's ``"features"`` entry), then, with ``channels_last``, :class:`ChannelsLast` laying
    each ``(planes, H, W)`` entry (a map observation's ``"map"``) out as ``(H, W, planes)``, as BenchMARL's
    ``Cnn`` model reads images. An empty list by default. BenchMARL applies them to its collection and test envs; whoever runs
    the trained policy elsewhere applies them too (the policy learned behind them), as
    :func:`~sb3_wildfire.experiments.marl.score_policy` does.

    :param config: a task's keywords (:func:`task_config`)
    :param device: the torch device of the factors
    """
    model = _model_config(config)
    transforms: list[Transform] = []
    scale = _check_scale(config.get("observation_scale"), model)
    if scale is not None:
        factors = torch.tensor(scale, dtype=torch.float32, device=device)
        key = _feature_key(scale, model)
        transforms.append(ObservationNorm(loc=torch.zeros_like(factors), scale=factors, in_keys=[key]))
    images = _image_keys(model)
    if config.get("channels_last", TASK_OPTIONS["channels_last"]) and images:
        transforms.append(ChannelsLast(in_keys=images))
    return transforms


def state_transforms(config: dict[str, Any], device: Any = "cpu") -> list[Transform]:
    """Return the transforms of the global state (``"state"``: QMIX's mixer, MAPPO's critic) that a task config asks.

    In this order: ``state_scale="unit"`` divides each plane by its largest value (the cell state by 2, the
    temperature by ``max_temperature``, the drones by ``n_drones``), an ``ObservationNorm``, so every number is
    in [0, 1]; ``state_size=K`` average-pools the ``(3, N, N)`` planes to ``(3, K, K)`` (:class:`PooledState`);
    with ``channels_last`` a ``(3, K, K)`` state is laid out ``(K, K, 3)`` for BenchMARL's ``Cnn``. An empty
    list by default: the state is the env's own.

    :param config: a task's keywords (:func:`task_config`)
    :param device: the torch device of the factors
    """
    model = _model_config(config)
    state_format = check_state_format(config.get("state_format", "grid"))
    transforms: list[Transform] = []
    if config.get("state_scale") == "unit":
        factors = torch.as_tensor(1.0 / state_space(model, state_format).high, dtype=torch.float32, device=device)
        transforms.append(ObservationNorm(loc=torch.zeros_like(factors), scale=factors, in_keys=["state"]))
    if config.get("state_size") is not None:
        transforms.append(PooledState(int(config["state_size"])))
    if config.get("channels_last", TASK_OPTIONS["channels_last"]) and state_format == "grid":
        transforms.append(ChannelsLast(in_keys=["state"]))
    return transforms


class ChannelsLast(PermuteTransform):
    """Lay ``(..., planes, H, W)`` entries out as ``(..., H, W, planes)``, contiguous, as BenchMARL's ``Cnn`` reads images.

    TorchRL's ``PermuteTransform`` of the last three dimensions, its output made contiguous (QMIX's mixer views
    the state flat).

    :param in_keys: the entries laid out
    """

    def __init__(self, in_keys: list[Any]) -> None:
        super().__init__(dims=[-2, -1, -3], in_keys=list(in_keys), out_keys=list(in_keys))

    def _apply_transform(self, observation: torch.Tensor) -> torch.Tensor:
        return super()._apply_transform(observation).contiguous()


class PooledState(ObservationTransform):
    """Average-pool ``(..., planes, N, N)`` entries to ``(..., planes, size, size)`` (torch's ``adaptive_avg_pool2d``).

    With ``N`` a multiple of ``size`` (the task's ``state_size`` must be one) each pixel is the mean of an
    ``N / size`` square of cells, plane by plane: of the cell states (0 healthy, 1 burning, 2 burned; once
    ``state_scale`` is ``"unit"``, half the share burning plus the share burned), of the temperatures, and of
    the drones per cell (the square's drones over its cells).

    :param size: the pixels along each side
    :param in_keys: the entries pooled (the global state by default)
    """

    def __init__(self, size: int, in_keys: list[Any] | None = None) -> None:
        keys = ["state"] if in_keys is None else list(in_keys)
        super().__init__(in_keys=keys, out_keys=list(keys))
        if isinstance(size, bool) or not isinstance(size, int) or size < 1:
            raise ValueError(f"`size` must be an int >= 1, got {size!r}")
        self.size = size

    def _apply_transform(self, state: torch.Tensor) -> torch.Tensor:
        lead = state.shape[:-3]
        pooled = torch.nn.functional.adaptive_avg_pool2d(state.reshape(-1, *state.shape[-3:]), self.size)
        return pooled.reshape(*lead, *pooled.shape[-3:])

    def _reset(self, tensordict: Any, tensordict_reset: Any) -> Any:
        with _set_missing_tolerance(self, True):
            return self._call(tensordict_reset)

    @_apply_to_composite
    def transform_observation_spec(self, observation_spec: TensorSpec) -> TensorSpec:
        space = observation_spec.space
        space.low = self._apply_transform(space.low)
        space.high = self._apply_transform(space.high)
        observation_spec.shape = space.low.shape
        return observation_spec


class WildfireClass(TaskClass):
    """BenchMARL's ``TaskClass`` of the wildfire: the batched TorchRL env, its specs and its step cap.

    Its config holds :class:`~sb3_wildfire.envs.torchrl_env.WildfireTorchRLEnv`'s keywords (``scenario``,
    ``state_format``, ``grid_size``, ``n_drones``, ``max_cycles``, ``observation``, ...) and the task's own
    (:data:`TASK_OPTIONS`), which say what the learner sees. Actions are discrete (8 moves), masked unless
    ``action_mask`` is false (then an algorithm sees no mask and a move off the grid is clipped per axis, as
    SB3's DQN acts on the vector env); ``observation_scale`` multiplies each drone's features by fixed factors,
    with a TorchRL ``ObservationNorm`` (:meth:`get_env_transforms`): ``"grid"`` gives the tuned SB3 presets'
    factors (:func:`~sb3_wildfire.envs.observations.observation_scale`), a list gives one factor per feature,
    ``None`` (the default) none. The global state (``"state"``) is given to algorithms that take one (QMIX's
    mixer, MAPPO's critic): ``state_scale="unit"`` puts each plane in [0, 1] and ``state_size`` pools it
    (:func:`state_transforms`); ``channels_last`` lays the images (a map observation's ``"map"``, a grid
    state) out as BenchMARL's ``Cnn`` model reads them (:func:`observation_transforms`,
    :func:`state_transforms`).

    :param name: the task's name (``"WILDFIRE"``)
    :param config: the env's and the task's keywords
    """

    def __init__(self, name: str, config: dict[str, Any] | None) -> None:
        super().__init__(name=name, config=task_config({} if config is None else config))

    def get_env_fun(self, num_envs: int, continuous_actions: bool, seed: int | None, device: Any) -> Callable[[], EnvBase]:
        if continuous_actions:
            raise ValueError("the wildfire's drones take discrete moves: `continuous_actions` must be False")
        config = {key: value for key, value in copy.deepcopy(self.config).items() if key not in TASK_OPTIONS}
        return lambda: WildfireTorchRLEnv(n_forests=num_envs, seed=seed, device=device, **config)

    def supports_continuous_actions(self) -> bool:
        return False

    def supports_discrete_actions(self) -> bool:
        return True

    def has_state(self) -> bool:
        """Say whether the env gives a global state: always (``"state"``)."""
        return True

    def has_render(self, env: EnvBase) -> bool:
        return False

    def max_steps(self, env: EnvBase) -> int:
        return int(env.config.max_cycles)

    def group_map(self, env: EnvBase) -> dict[str, list[str]]:
        return {GROUP: list(env.agent_names)}

    def _group_spec(self, env: EnvBase, key: str) -> Composite:
        spec = env.full_observation_spec_unbatched
        return Composite({GROUP: Composite({key: spec[GROUP, key].clone()}, shape=spec[GROUP].shape)})

    def observation_spec(self, env: EnvBase) -> Composite:
        return self._group_spec(env, "observation")

    def info_spec(self, env: EnvBase) -> Composite | None:
        return self._group_spec(env, "info")

    def state_spec(self, env: EnvBase) -> Composite | None:
        return Composite({"state": env.full_observation_spec_unbatched["state"].clone()})

    def action_mask_spec(self, env: EnvBase) -> Composite | None:
        return self._group_spec(env, "action_mask") if self.config.get("action_mask", TASK_OPTIONS["action_mask"]) else None

    def get_env_transforms(self, env: EnvBase) -> list[Transform]:
        """Return the task's transforms of ``env``: :func:`observation_transforms`, then :func:`state_transforms`."""
        return [*observation_transforms(self.config, env.device), *state_transforms(self.config, env.device)]

    def action_spec(self, env: EnvBase) -> Composite:
        return env.full_action_spec_unbatched

    @staticmethod
    def env_name() -> str:
        return "wildfire"


class WildfireTask(Task):
    """BenchMARL's enum of the wildfire's tasks: ``WILDFIRE``, configured by the shipped :data:`TASK_CONFIG`."""

    WILDFIRE = None

    @staticmethod
    def associated_class() -> type[WildfireClass]:
        return WildfireClass

    def get_from_yaml(self, path: str | Path | None = None) -> TaskClass:
        """Return the task configured by the YAML at ``path`` (``None``: the shipped :data:`TASK_CONFIG`).

        :param path: a YAML file of env keywords
        """
        text = TASK_CONFIG.read_text() if path is None else Path(path).read_text()
        return self.get_task(config=yaml.safe_load(text) or {})
