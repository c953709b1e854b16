"""The algorithm's keyword arguments of a run (``train(hyperparams=...)``): their checks, and those of the env."""

from __future__ import annotations

import inspect
from typing import TYPE_CHECKING, Any

from sb3_wildfire.common.validation import check_float, check_int

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = ["ENV_HYPERPARAMS", "check_hyperparams", "init_parameters", "wrap_for_hyperparams"]


def check_hyperparams(cls: type[BaseAlgorithm], params: dict[str, Any]) -> None:
    """Refuse unknown keyword arguments, or ones ``train`` sets itself, before any file is written."""
    accepted = (init_parameters(cls) - {"self", "policy", "env"}) | set(ENV_HYPERPARAMS)
    reserved = {"seed", "tensorboard_log", "verbose", "device", "_init_setup_model"}
    unknown = sorted(set(params) - accepted)
    if unknown:
        raise ValueError(
            f"`hyperparams` has keys {cls.__name__} does not take: {unknown}; it takes {sorted(accepted - reserved)}"
        )
    if params.get("normalize_reward") and "gamma" not in accepted:
        raise ValueError(f"`hyperparams['normalize_reward']` scales discounted returns: {cls.__name__} has no discount")
    clashing = sorted(set(params) & reserved)
    if clashing:
        raise ValueError(f"`hyperparams` must not set {clashing}: train() sets them (use its own arguments)")
    for name, value in params.items():  # the values SB3 would reject deep inside, or not at all
        if name in _POSITIVE_INTS:
            check_int(f"hyperparams['{name}']", value, 1)
        elif name == "learning_starts":
            check_int(f"hyperparams['{name}']", value, 0)
        elif name == "gradient_steps":
            check_int(f"hyperparams['{name}']", value, -1)
        elif name in _UNIT_FLOATS:
            check_float(f"hyperparams['{name}']", value, 0.0, 1.0)
        elif name in ("learning_rate", "max_grad_norm", "exploration_fraction") and not callable(value):
            check_float(f"hyperparams['{name}']", value, 0.0, low_open=True)
        elif name == "train_freq" and not isinstance(value, (list, tuple)):
            check_int(f"hyperparams['{name}']", value, 1)
        elif name in ENV_HYPERPARAMS and not isinstance(value, bool):
            raise ValueError(f"`hyperparams['{name}']` must be True or False, got {value!r}")


def init_parameters(cls: type) -> set[str]:
    """Return the keyword arguments ``cls(...)`` takes, following ``**kwargs`` up to the base classes."""
    accepted: set[str] = set()
    for klass in cls.__mro__:
        if "__init__" not in vars(klass):
            continue
        parameters = inspect.signature(vars(klass)["__init__"]).parameters.values()
        accepted |= {p.name for p in parameters if p.kind not in (p.VAR_KEYWORD, p.VAR_POSITIONAL)}
        if not any(p.kind == p.VAR_KEYWORD for p in parameters):
            break
    return accepted


#: Hyperparameters of the training env rather than of the algorithm: ``normalize_reward`` trains on rewards scaled
#: by a running estimate of the discounted return's spread (SB3's ``VecNormalize(norm_obs=False, norm_reward=True)``,
#: rl-zoo3's ``normalize`` without the observations, which the policy scales itself). ``train`` takes them out of
#: the algorithm's keywords; the run's ``config.json`` keeps them, so a resume wraps its env the same way.
ENV_HYPERPARAMS = ("normalize_reward",)


def wrap_for_hyperparams(env: Any, params: dict[str, Any], cls: type[BaseAlgorithm]) -> Any:
    """Take :data:`ENV_HYPERPARAMS` out of ``params`` (in place) and return ``env`` wrapped as they ask.

    ``normalize_reward``: SB3's ``VecNormalize`` of the rewards only, discounted with the learner's ``gamma``
    (``params``'s, else ``cls``'s default).
    """
    from stable_baselines3.common.vec_env import VecNormalize

    env_params = {name: params.pop(name) for name in ENV_HYPERPARAMS if name in params}
    if env_params.get("normalize_reward"):
        gamma = params.get("gamma", inspect.signature(cls).parameters["gamma"].default)
        env = VecNormalize(env, norm_obs=False, norm_reward=True, gamma=gamma)
    return env


#: Hyperparameters that must be integers >= 1, and floats in [0, 1].
_POSITIVE_INTS = ("batch_size", "buffer_size", "target_update_interval", "n_steps", "n_epochs")
_UNIT_FLOATS = ("gamma", "tau", "exploration_initial_eps", "exploration_final_eps", "gae_lambda")
