"""Named sets of the model's keywords: the paper's calm forest and weather to study beyond it.

``parallel_env(scenario="windy")``, ``make_vec_env(scenario="windy")`` and ``--scenario windy`` on every
command start from a scenario's keywords; keywords given beside it override them.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from sb3_wildfire.common.validation import check_choice

__all__ = ["HARDEST_SCENARIO", "SCENARIOS", "scenario_kwargs"]

#: Every scenario, by name: the keywords it sets (the others keep their defaults).
SCENARIOS: dict[str, dict[str, Any]] = {
    # the paper's model: no wind, dry fuel, flat ground, the fire lit at the centre
    "paper": {},
    # a steady breeze of 8 m/s from a direction drawn per fire, turning by a 5-degree random walk per step
    "windy": {"wind_speed": 8.0, "wind_direction": None, "wind_drift": 5.0},
    # damp fuel: a third of the moisture of extinction on average, patchy, with a daily cycle
    "humid": {"moisture": 0.35, "moisture_variation": 0.15, "moisture_cycle": 0.1},
    # hills of 150 m relief over the 960 m forest, the fire lit anywhere
    "hills": {"terrain_relief": 150.0, "ignition": "random"},
    # all of it at once: a strong shifting wind over dry, patchy fuel and hills, lit anywhere
    "dry-windy-hills": {
        "wind_speed": 12.0,
        "wind_direction": None,
        "wind_drift": 5.0,
        "moisture": 0.1,
        "moisture_variation": 0.1,
        "moisture_cycle": 0.05,
        "terrain_relief": 150.0,
        "ignition": "random",
    },
}
# the Spetses fire model as calibrated (Alexandridis et al. 2008: base rate p_h = 0.58) over the same dry
# patchy fuel and hills with an 8 m/s shifting wind: the one scenario harder than the calm forest
SCENARIOS["spetses"] = {**SCENARIOS["dry-windy-hills"], "ignition_rate": 0.58, "wind_speed": 8.0}

#: The hardest scenario: the one a second pretrained model is shipped for.
HARDEST_SCENARIO = "spetses"


def scenario_kwargs(scenario: str | None, env_kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """Return the keywords of ``scenario`` (``None``: none) updated by ``env_kwargs``."""
    if scenario is None:
        return dict(env_kwargs)
    return {**SCENARIOS[check_choice("scenario", scenario, SCENARIOS)], **env_kwargs}
