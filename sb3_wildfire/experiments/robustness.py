"""Robustness: models and baselines scored as one weather factor sweeps, with everything else held calm.

``sb3-wildfire experiment robustness`` scores, on the same fires at each point,

- the shipped calm model (trained without weather; ``weather_features=False``, so it keeps the paper's 15
  features while the weather changes the fire),
- a weather-trained model: the ``weather`` sweep's seed-0 MADQN of the ``windy`` scenario on the wind axis
  and of the ``humid`` scenario on the moisture axis (they sense the weather),
- the local greedy and the full-map oracle,

at wind speeds 0, 2, 5, 10 and 15 m/s (a direction drawn per fire, no drift) and at fuel moistures 0 to
0.8 (uniform, no variation or cycle). A model that senses a factor has no feature for it where the factor
is exactly 0 (the paper's observation), so a weather-trained model is scored there under a faint
:data:`FAINT` (its features read about 0; the wind factor is within 0.03% of 1 and the moisture damping
0.997).

Each point is written to ``OUTPUT/robustness/results.json`` as soon as it is scored, so a stopped run goes
on where it stopped; :func:`plot_robustness` draws the figure.
"""

from __future__ import annotations

import json
import os
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from sb3_wildfire.common.files import write_json
from sb3_wildfire.common.validation import check_seed
from sb3_wildfire.evaluation import EVAL_SEED, check_episodes, evaluate
from sb3_wildfire.evaluation.baselines import evaluate_baseline
from sb3_wildfire.experiments.drawing import pyplot, save_figure
from sb3_wildfire.experiments.results import load_results_file
from sb3_wildfire.runs.model_files import load_model
from sb3_wildfire.runs.pretrained import pretrained_model_path

__all__ = ["AXES", "FAINT", "RESULTS_FIELDS", "load_robustness", "plot_robustness", "robustness_env", "run_robustness"]

#: The values of each weather factor the sweep scores, and its label.
AXES: dict[str, tuple[tuple[float, ...], str]] = {
    "wind_speed": ((0.0, 2.0, 5.0, 10.0, 15.0), "wind speed (m/s)"),
    "moisture": ((0.0, 0.2, 0.4, 0.6, 0.8), "fuel moisture (fraction of extinction)"),
}
#: The value standing in for 0 for a model that senses the factor.
FAINT = 1e-3
#: The ``weather`` sweep's scenario whose model is scored on each axis.
TRAINED_ON = {"wind_speed": "windy", "moisture": "humid"}
#: The policies of each point: label, and whether it is the shipped model, the weather-trained one or a baseline.
POLICIES = ("shipped calm model", "weather-trained model", "local greedy", "full-map oracle")


def robustness_env(axis: str, value: float, senses_weather: bool) -> dict[str, Any]:
    """Return the env keywords of one point: ``axis`` at ``value``, every other factor off."""
    if senses_weather and value == 0.0:
        value = FAINT
    kwargs: dict[str, Any] = {axis: value, "weather_features": senses_weather}
    if axis == "wind_speed":
        kwargs["wind_direction"] = None  # drawn per fire
    return kwargs


def _trained_model(output: Path, axis: str) -> Path:
    """Return the weather sweep's seed-0 model of the scenario scored on ``axis``."""
    result_file = output / "weather" / f"{TRAINED_ON[axis]}_dqn_seed0.json"
    if not result_file.is_file():
        raise FileNotFoundError(
            f"{str(result_file)!r} is missing: run `sb3-wildfire experiment weather --output {output}` first "
            f"(the robustness sweep scores its {TRAINED_ON[axis]} model)"
        )
    return output / "weather" / json.loads(result_file.read_text())["model"]


def run_robustness(output: str | os.PathLike, episodes: int = 500, seed: int = EVAL_SEED, verbose: int = 1) -> dict[str, Any]:
    """Score every policy at every point of :data:`AXES` on ``episodes`` fires of ``seed``; return the results.

    The results (``{"episodes", "seed", "points": [{"axis", "value", "policy", "score_mean",
    "score_ci95", "env_kwargs"}]}``) are kept in ``OUTPUT/robustness/results.json``, written after each
    point; points already there for the same ``episodes`` and ``seed`` are not scored again.
    """
    episodes = check_episodes(episodes)
    seed = int(check_seed("seed", seed, optional=False))  # type: ignore[arg-type]
    output = Path(output)
    models = {axis: _trained_model(output, axis) for axis in AXES}  # every input checked before any scoring
    results_file = output / "robustness" / "results.json"
    results: dict[str, Any] = {"episodes": episodes, "seed": seed, "points": []}
    if results_file.is_file():
        kept = load_robustness(results_file)
        if (kept.get("episodes"), kept.get("seed")) == (episodes, seed):
            results = kept
    done = {(p["axis"], p["value"], p["policy"]) for p in results["points"]}
    shipped = load_model(pretrained_model_path())
    trained = {axis: load_model(path) for axis, path in models.items()}
    for axis, (values, _) in AXES.items():
        for value in values:
            for policy in POLICIES:
                if (axis, value, policy) in done:
                    continue
                senses = policy == "weather-trained model"
                env_kwargs = robustness_env(axis, value, senses)
                if policy in ("local greedy", "full-map oracle"):
                    name = "greedy" if policy == "local greedy" else "oracle"
                    scored = evaluate_baseline(name, episodes, seed=seed, **env_kwargs)
                else:
                    model = trained[axis] if senses else shipped
                    with warnings.catch_warnings():  # other wind bounds than in training: the transfer measured here
                        warnings.filterwarnings("ignore", "the model was trained on observations of other bounds")
                        scored = evaluate(model, episodes, seed=seed, **env_kwargs)
                point = {"axis": axis, "value": value, "policy": policy, "env_kwargs": env_kwargs}
                point.update(score_mean=scored.mean_score, score_ci95=scored.score_ci95)
                results["points"].append(point)
                results_file.parent.mkdir(parents=True, exist_ok=True)
                write_json(results_file, results)
                if verbose:
                    print(f"{axis}={value:g} {policy}: {scored.mean_score:.3f} ± {scored.score_ci95:.3f}", flush=True)
    results["models"] = {"shipped calm model": str(pretrained_model_path().name), **{a: str(p) for a, p in models.items()}}
    write_json(results_file, results)
    return results


#: The fields of the robustness results that the table and the figure read
#: (:func:`~sb3_wildfire.experiments.results.check_fields`).
RESULTS_FIELDS: dict[str, Any] = {
    "episodes": "int",
    "seed": "int",
    "points": [{"axis": "str", "value": "number", "policy": "str", "score_mean": "number", "score_ci95": "number"}],
}


def load_robustness(path: str | os.PathLike) -> dict[str, Any]:
    """Return the robustness results of ``path`` (a ``results.json``), or raise naming the file.

    A missing file raises ``FileNotFoundError``; one that does not hold the results (:data:`RESULTS_FIELDS`:
    half-written, crafted) ``ValueError``, and nothing is written over it.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no robustness results at {str(path)!r}: run `sb3-wildfire experiment robustness` first")
    return load_results_file(path, RESULTS_FIELDS, "robustness results")


def plot_robustness(results: Mapping[str, Any] | str | os.PathLike, path: str | os.PathLike) -> Path:
    """Draw the score against each weather factor, one panel per axis, 95% CIs over fires; write a PNG.

    ``results`` is what :func:`run_robustness` returns, or its ``results.json``.
    """
    if not isinstance(results, Mapping):
        results = load_robustness(results)
    plt = pyplot()
    figure, panels = plt.subplots(1, len(AXES), figsize=(10, 4), sharey=True)
    styles = {
        "shipped calm model": {"marker": "o"},
        "weather-trained model": {"marker": "s"},
        "local greedy": {"linestyle": ":", "color": "gray", "marker": "."},
        "full-map oracle": {"linestyle": "--", "color": "black", "marker": "."},
    }
    for axes, (axis, (values, label)) in zip(panels, AXES.items(), strict=True):
        for policy in POLICIES:
            points = sorted(
                (p["value"], p["score_mean"], p["score_ci95"])
                for p in results["points"]
                if (p["axis"], p["policy"]) == (axis, policy)
            )
            if points:
                x, y, err = np.array(points).T
                name = f"{policy} ({TRAINED_ON[axis]})" if policy == "weather-trained model" else policy
                axes.errorbar(x, y, yerr=err, capsize=3, label=name, **styles[policy])
        axes.set_xlabel(label)
        axes.set_xticks(values)
        axes.grid(alpha=0.3)
        axes.legend(fontsize=8)
    panels[0].set_ylabel(f"score ({results['episodes']} fires per point, 95% CI)")
    figure.suptitle("Robustness: score as one weather factor changes (everything else calm)")
    figure.tight_layout()
    return save_figure(figure, path)
