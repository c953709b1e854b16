"""The guidance keywords of :mod:`sb3_wildfire.guidance`, their defaults and their checks (cheap to import)."""

from __future__ import annotations

from typing import Any

from sb3_wildfire.common.validation import check_bool, check_choice, check_float, check_int

__all__ = ["GUIDES", "GUIDE_KWARGS", "GUIDE_STREAM", "check_guidance"]

#: The heuristics a model can be guided by (``"none"``: no guided exploration).
GUIDES = ("none", "greedy", "oracle")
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
        "guide": check_choice("guide", guide, GUIDES),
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
            f"{list(GUIDES[1:])} (with `guide_fraction=0` for demonstrations without guided exploration), got 'none'"
        )
    if checked["margin_weight"] and not checked["demo_fires"]:
        raise ValueError(f"`margin_weight` ({checked['margin_weight']}) needs demonstrations: give `demo_fires` > 0")
    if checked["pretrain_steps"] and not checked["demo_fires"]:
        raise ValueError(f"`pretrain_steps` ({checked['pretrain_steps']}) trains on demonstrations: give `demo_fires` > 0")
    return checked
