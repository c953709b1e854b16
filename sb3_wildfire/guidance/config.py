"""The guidance keywords, written once: their defaults, their checks and the signature they give the guided algorithms.

Cheap to import (no torch, no SB3): the command line reads its flags and their defaults from here.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any, TypeVar

from sb3_wildfire.common.validation import check_bool, check_choice, check_float, check_int
from sb3_wildfire.envs.heuristics import heuristic_names

__all__ = [
    "DEMO_FORESTS",
    "GUIDES",  # noqa: F822 (served by __getattr__ from the heuristics registry)
    "GUIDE_HELP",
    "GUIDE_KWARGS",
    "GUIDE_STREAM",
    "PRETRAIN_TARGET_INTERVAL",
    "check_guidance",
    "guide_names",
    "split_guidance",
    "with_guidance_signature",
]
#: The constructor keywords of guidance, with their defaults.
GUIDE_KWARGS: dict[str, Any] = {
    "guide": "none",
    "guide_fraction": 1.0,
    "guide_decay": 0.0,
    "demo_fires": 0,
    "protect_demos": False,
    "margin_weight": 0.0,
    "margin": 0.8,
    "pretrain_steps": 0,
}
#: What each keyword does, one line each (the command line's help and the guided algorithms' docs).
GUIDE_HELP: dict[str, str] = {
    "guide": "the heuristic behind guided exploration and the demonstrations ('none': no guidance)",
    "guide_fraction": "share of exploratory actions the heuristic takes, in [0, 1]",
    "guide_decay": "share of training over which that share falls linearly to 0 (0: constant)",
    "demo_fires": "fires played by the heuristic into the replay buffer before learning",
    "protect_demos": "keep the demonstrations in the replay buffer for good",
    "margin_weight": "weight of DQfD's large-margin loss on demonstration rows (0: off)",
    "margin": "the margin l of that loss",
    "pretrain_steps": "gradient steps on the demonstrations alone before the first environment step",
}
#: Most forests the demonstrations are played on at once.
DEMO_FORESTS = 16
#: Gradient steps between target-network copies during pre-training.
PRETRAIN_TARGET_INTERVAL = 250
#: Second word of the guidance generator's seed, ``[seed, GUIDE_STREAM]``: a stream apart from SB3's.
GUIDE_STREAM = 0x6775696465  # "guide"


def check_guidance(
    guide: Any = "none",
    guide_fraction: Any = 1.0,
    guide_decay: Any = 0.0,
    demo_fires: Any = 0,
    protect_demos: Any = False,
    margin_weight: Any = 0.0,
    margin: Any = 0.8,
    pretrain_steps: Any = 0,
) -> dict[str, Any]:
    """Return the guidance keywords checked (a clear error names the argument, its value and what is allowed).

    ``guide`` names the heuristic of both guided exploration (``guide_fraction > 0``) and the
    demonstrations, so ``demo_fires > 0`` needs a ``guide`` other than ``"none"`` (``guide_fraction=0``
    gives demonstrations without guided exploration), and the margin loss and pre-training need
    demonstrations.
    """
    checked = {
        "guide": check_choice("guide", guide, guide_names()),
        "guide_fraction": check_float("guide_fraction", guide_fraction, 0.0, 1.0),
        "guide_decay": check_float("guide_decay", guide_decay, 0.0),
        "demo_fires": check_int("demo_fires", demo_fires, 0),
        "protect_demos": check_bool("protect_demos", protect_demos),
        "margin_weight": check_float("margin_weight", margin_weight, 0.0),
        "margin": check_float("margin", margin, 0.0),
        "pretrain_steps": check_int("pretrain_steps", pretrain_steps, 0),
    }
    if checked["demo_fires"] and checked["guide"] == "none":
        raise ValueError(
            f"`demo_fires` ({checked['demo_fires']}) needs a heuristic to play them: `guide` must be one of "
            f"{list(guide_names()[1:])} (with `guide_fraction=0` for demonstrations without guided exploration), got 'none'"
        )
    if checked["margin_weight"] and not checked["demo_fires"]:
        raise ValueError(f"`margin_weight` ({checked['margin_weight']}) needs demonstrations: give `demo_fires` > 0")
    if checked["pretrain_steps"] and not checked["demo_fires"]:
        raise ValueError(f"`pretrain_steps` ({checked['pretrain_steps']}) trains on demonstrations: give `demo_fires` > 0")
    return checked


def guide_names() -> tuple[str, ...]:
    """Return the guides: ``"none"`` (no guidance), then every registered heuristic that can guide."""
    return heuristic_names(with_none=True, guides=True)


def __getattr__(name: str) -> Any:
    if name == "GUIDES":  # read from the heuristics registry each time, so a heuristic registered later is a guide
        return guide_names()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def split_guidance(kwargs: dict[str, Any]) -> dict[str, Any]:
    """Remove the guidance keywords from ``kwargs`` and return them (those not given keep their defaults)."""
    return {name: kwargs.pop(name, default) for name, default in GUIDE_KWARGS.items()}


T = TypeVar("T", bound=type)


def with_guidance_signature(cls: T) -> T:
    """Give ``cls.__init__(policy, env, **kwargs)`` the signature with every guidance keyword and its default.

    The guided algorithms take the keywords through ``**kwargs`` (:func:`split_guidance`), written once in
    :data:`GUIDE_KWARGS`; ``inspect.signature`` (the docs, the command line) sees them as parameters.
    """
    init: Callable[..., None] = cls.__init__  # type: ignore[misc]
    parameters = list(inspect.signature(init).parameters.values())
    var_keyword = [parameter for parameter in parameters if parameter.kind is inspect.Parameter.VAR_KEYWORD]
    positional = [parameter for parameter in parameters if parameter.kind is not inspect.Parameter.VAR_KEYWORD]
    guidance = [
        inspect.Parameter(name, inspect.Parameter.POSITIONAL_OR_KEYWORD, default=default)
        for name, default in GUIDE_KWARGS.items()
    ]
    init.__signature__ = inspect.Signature([*positional, *guidance, *var_keyword])  # type: ignore[attr-defined]
    return cls
