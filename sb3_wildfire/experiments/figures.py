"""The sweeps' figures: Fig. 5b (``drones``), the ``guidance`` and ``algorithms`` curves, ``marl`` and ``transfer``."""

from __future__ import annotations

import os
import textwrap
from pathlib import Path
from typing import Any

import numpy as np

from sb3_wildfire.algos import PRESETS
from sb3_wildfire.common.validation import check_choice
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.evaluation import mean_ci
from sb3_wildfire.experiments.drawing import pyplot, save_figure
from sb3_wildfire.experiments.marl import marl_summary
from sb3_wildfire.experiments.results import load_results
from sb3_wildfire.experiments.sweeps import COMPARISON_SCENARIO, GUIDANCE_TARGET, GUIDANCE_VARIANTS, compared_algos
from sb3_wildfire.experiments.transfer import BASELINES, load_transfer, score_matrix

__all__ = [
    "ALGORITHMS_AXES",
    "DRONES_AXIS",
    "PLOTS",
    "plot_algorithms",
    "plot_drones",
    "plot_guidance",
    "plot_marl",
    "plot_transfer",
]

#: How Fig. 5b draws the coordinated heuristic.
_COORDINATED_STYLE = {"linestyle": "-.", "color": "darkgoldenrod"}
#: The team sizes of Fig. 5b (the drones experiment's).
DRONES_AXIS = range(1, 9)
#: The figures ``sb3-wildfire plot`` draws: these, and the runs' ``compare`` and ``curves`` (:mod:`.curves`).
PLOTS = ("algorithms", "compare", "curves", "drones", "guidance", "marl", "transfer")


def plot_drones(results_dir: str | os.PathLike, path: str | os.PathLike, transfer: Any = None) -> Path:
    """Draw Fig. 5b from the finished ``drones`` jobs under ``results_dir`` and write it as PNG to ``path``.

    Each model's final score (mean over its ``final_episodes`` fires), averaged over seeds, against the
    number of drones, help feature on and off, with 95% CIs over seeds (Student t; none for a point with
    one seed), beside the local greedy and full-map oracle baselines. With ``transfer`` (transfer results:
    what :func:`~sb3_wildfire.experiments.transfer.run_transfer` returns, its ``results.json`` or the folder
    holding ``transfer/``), every model of those results and the coordinated heuristic are drawn too, each
    at the drones jobs' grid with the 95% CI of its mean over the cell's fires: models trained for one team
    (zero-shot) or for many, beside the models trained for each team size. The file is written atomically,
    so a reader never sees half a figure. Needs matplotlib (the ``experiments`` extra).
    """
    results = load_results("drones", results_dir)
    if not results:
        raise FileNotFoundError(f"no finished drones job under {str(Path(results_dir) / 'drones')!r}")
    plt = pyplot()
    figure, axes = plt.subplots(figsize=(7.5, 4.5) if transfer is not None else (6.5, 4))
    seeds_per_point = []
    lines: list[tuple[str, dict[str, Any], dict[str, Any], float]] = [
        ("help feature on", {"algo": "dqn", "help_feature": True}, {"marker": "o"}, -0.06),
        ("help feature off", {"algo": "dqn", "help_feature": False}, {"marker": "s"}, 0.06),
        ("local greedy baseline", {"algo": "baseline", "policy": "greedy"}, {"linestyle": ":", "color": "gray"}, 0.0),
        ("full-map oracle", {"algo": "baseline", "policy": "oracle"}, {"linestyle": "--", "color": "black"}, 0.0),
        ("coordinated full map", {"algo": "baseline", "policy": "coordinated"}, _COORDINATED_STYLE, 0.0),
    ]
    for label, match, style, offset in lines:  # offsets keep the two models' error bars apart
        points = []
        for n_drones in DRONES_AXIS:
            scores = [r["score_mean"] for r in results if _matches(r["job"], n_drones, match)]
            if scores:
                if match["algo"] != "baseline":
                    seeds_per_point.append(len(scores))
                mean, half = mean_ci(np.array(scores))
                points.append((n_drones, mean, half if len(scores) > 1 else 0.0))
        if points:
            x, y, err = np.array(points).T
            axes.errorbar(x + offset, y, yerr=err, capsize=3, label=label, **style)
    seeds_per_point = seeds_per_point or [0]
    low, high = min(seeds_per_point), max(seeds_per_point)
    seeds = f"{low}" if low == high else f"{low} to {high}"
    episodes = sorted({r["episodes"] for r in results})
    if transfer is not None:
        grids = {r["job"]["env_kwargs"].get("grid_size", WildfireConfig().grid_size) for r in results}
        coordinated = any(r["job"].get("policy") == "coordinated" for r in results)  # drawn from the drones jobs
        grid = grids.pop() if len(grids) == 1 else WildfireConfig().grid_size
        _draw_transfer_lines(axes, transfer, grid, with_coordinated=not coordinated)
    axes.set_xlabel("drones")
    axes.set_ylabel(f"score ({'/'.join(map(str, episodes))} fires per model)")
    title = f"Score against team size: mean and 95% CI over {seeds} seeds per point"
    if transfer is not None:
        title = f"Score against team size: per-size models over {seeds} seeds, single models over their fires"
    axes.set_title(title, fontsize=10 if transfer is not None else None)
    axes.set_xticks(DRONES_AXIS)
    axes.legend(fontsize=8 if transfer is not None else None)
    axes.grid(alpha=0.3)
    figure.tight_layout()
    return save_figure(figure, path)


def _draw_transfer_lines(axes: Any, transfer: Any, grid_size: int, with_coordinated: bool = True) -> None:
    """Draw each model of the ``transfer`` results (and the coordinated heuristic) at ``grid_size`` against the team size."""
    transfer = load_transfer(transfer)
    cells = [cell for cell in transfer["cells"] if cell["grid_size"] == grid_size and cell["n_drones"] in DRONES_AXIS]
    if not cells:
        raise ValueError(
            f"the transfer results hold no cell of grid {grid_size} with {DRONES_AXIS[0]} to {DRONES_AXIS[-1]} drones"
        )
    policies = [*transfer.get("models", {}), *(["coordinated full map"] if with_coordinated else [])]
    markers = iter("^vD<>px*")
    for policy in policies:
        points = sorted((c["n_drones"], c["score_mean"], c["score_ci95"]) for c in cells if c["policy"] == policy)
        if not points:
            continue
        x, y, err = np.array(points).T
        style = _COORDINATED_STYLE if policy == "coordinated full map" else {"marker": next(markers)}
        label = f"{policy} ({transfer['episodes']} fires)"
        axes.errorbar(x, y, yerr=err, capsize=2, label=label, linewidth=1, markersize=4, **style)


def plot_marl(results_dir: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Draw the MARL comparison: each algorithm's score (mean and 95% CI over seeds), calm air and each scenario.

    One panel per weather; the bars are BenchMARL's algorithms of the ``marl`` jobs under ``results_dir``
    (:func:`~sb3_wildfire.experiments.marl.marl_summary`) and the ``algorithms`` sweep's tuned MADQN; the full-map
    oracle and the coordinated heuristic are lines. Written as PNG, atomically. Needs matplotlib.
    """
    rows = marl_summary(results_dir)
    if all(row["reference"] for row in rows):
        raise FileNotFoundError(f"no finished marl job under {str(Path(results_dir) / 'marl')!r}")
    weathers = list(dict.fromkeys(row["scenario"] for row in rows))
    most = max(sum(row["scenario"] == weather and row["frames"] is not None for row in rows) for weather in weathers)
    width = max(5.0, 0.75 * most + 1.0)  # each panel as wide as its bars need
    plt = pyplot()
    figure, panels = plt.subplots(1, len(weathers), figsize=(width * len(weathers), 4), sharey=True, squeeze=False)
    for axes, weather in zip(panels[0], weathers, strict=True):
        here = [row for row in rows if row["scenario"] == weather]
        bars = [row for row in here if row["frames"] is not None]
        x = np.arange(len(bars))
        colours = ["tab:orange" if row["reference"] else "tab:blue" for row in bars]
        axes.bar(x, [row["score_mean"] for row in bars], yerr=[row["score_ci95"] for row in bars], capsize=3, color=colours)
        axes.set_xticks(x, [textwrap.fill(row["label"].split(" (")[0], 9) for row in bars], fontsize=8)  # two lines or more
        for row, style in zip([row for row in here if row["frames"] is None], ("--", ":"), strict=False):
            axes.axhline(row["score_mean"], color="black", linestyle=style, linewidth=1, label=row["label"])
        frames = sorted({row["frames"] for row in bars})
        axes.set_title(f"{weather or 'calm air'} ({'/'.join(f'{n:,}' for n in frames)} frames)")
        axes.grid(alpha=0.3, axis="y")
        axes.legend(fontsize=8, loc="lower right")
    panels[0][0].set_ylabel("score (mean and 95% CI over seeds)")
    low = min(row["score_mean"] - row["score_ci95"] for row in rows)
    panels[0][0].set_ylim(max(0.0, low - 0.05), 1.0)
    figure.suptitle("BenchMARL's algorithms against the shared MADQN, grid 32 with 5 drones")
    figure.tight_layout()
    return save_figure(figure, path)


def plot_guidance(results_dir: str | os.PathLike, path: str | os.PathLike, points: int = 60, x: str = "fires_trained") -> Path:
    """Draw the ``guidance`` sweep's learning curves: evaluation score against fires trained, per variant.

    One panel per preset (tuned, paper), one line per variant: the mean over seeds of each seed's
    200-fire evaluation scores, interpolated linearly on a common grid of ``points`` fire counts (up to the
    fewest fires any of its seeds trained), with a 95% band over seeds (Student t; none with one seed).
    Fires are training fires (a variant's demonstration fires are not counted); guided fires are shorter,
    so ``x="timesteps"`` draws the same curves against timesteps. Written as PNG, atomically. Needs
    matplotlib (the ``experiments`` extra).
    """
    check_choice("x", x, ("fires_trained", "timesteps"))
    results = [r for r in load_results("guidance", results_dir) if r.get("evaluations")]
    if not results:
        raise FileNotFoundError(f"no finished guidance job under {str(Path(results_dir) / 'guidance')!r}")
    plt = pyplot()
    figure, panels = plt.subplots(1, len(PRESETS), figsize=(11, 4), sharey=True)
    for axes, preset in zip(panels, PRESETS, strict=True):
        for variant in GUIDANCE_VARIANTS:
            runs = [r["evaluations"] for r in results if r["job"]["config"] == f"{variant}_{preset}"]
            _draw_band(axes, runs, x, variant, points)
        axes.axhline(GUIDANCE_TARGET, color="gray", linestyle=":", linewidth=1)
        axes.set_title(f"{preset} preset")
        axes.set_xlabel("fires trained" if x == "fires_trained" else "timesteps")
        axes.grid(alpha=0.3)
        if axes.get_lines()[:-1]:  # a variant's line besides the target's
            axes.legend(fontsize=8)
    panels[0].set_ylabel("evaluation score (200 fires)")
    against = "fires trained" if x == "fires_trained" else "timesteps"
    figure.suptitle(f"Heuristic guidance: evaluation score against {against}, mean and 95% band over seeds")
    figure.tight_layout()
    return save_figure(figure, path)


def _draw_band(axes: Any, runs: list[list[dict[str, Any]]], x: str, label: str, points: int) -> None:
    """Draw the mean over ``runs`` (each a list of evaluation records) of the score against ``x``, with its 95% band.

    The curves are interpolated linearly on a common grid of ``points`` values, from the latest first value of
    ``x`` to the earliest last one; the band (Student t) is drawn with two runs or more. Nothing for no run.
    """
    curves = [(np.array([e[x] for e in run], dtype=float), np.array([e["score_mean"] for e in run])) for run in runs]
    curves = [(xs, scores) for xs, scores in curves if len(xs) and np.all(np.isfinite(xs))]
    if not curves:
        return
    top = min(xs[-1] for xs, _ in curves)
    low = max(xs[0] for xs, _ in curves)
    grid = np.linspace(low, top, points) if top > low else np.array([top])
    values = np.array([np.interp(grid, xs, scores) for xs, scores in curves])
    mean = values.mean(axis=0)
    line = axes.plot(grid, mean, label=f"{label} ({len(curves)} seed{'s' * (len(curves) > 1)})")[0]
    if len(curves) > 1:
        half = np.array([mean_ci(column)[1] for column in values.T])
        axes.fill_between(grid, mean - half, mean + half, color=line.get_color(), alpha=0.2)


#: The x axes of :func:`plot_algorithms`: the key of the sweep's evaluation records and its label.
ALGORITHMS_AXES = {
    "fires": ("fires_trained", "fires trained"),
    "seconds": ("learning_cpu_seconds", "learning time (CPU s of one thread, evaluations not counted)"),
}


def plot_algorithms(results_dir: str | os.PathLike, path: str | os.PathLike, x: str = "fires", points: int = 60) -> Path:
    """Draw the ``algorithms`` sweep: evaluation score against fires trained (or learning seconds), per algorithm.

    One panel per weather of the sweep (calm air, then :data:`~sb3_wildfire.experiments.sweeps.COMPARISON_SCENARIO`,
    where it has results), one line per algorithm with its tuned preset: the mean over seeds of each seed's
    200-fire evaluation scores with a 95% band over seeds, as :func:`plot_guidance`. ``x="seconds"`` draws
    them against each job's learning CPU seconds (one torch thread, the evaluations' seconds taken out).
    Written as PNG, atomically. Needs matplotlib (the ``experiments`` extra).
    """
    check_choice("x", x, ALGORITHMS_AXES)
    key, label = ALGORITHMS_AXES[x]
    results = [r for r in load_results("algorithms", results_dir) if r.get("evaluations")]
    if not results:
        raise FileNotFoundError(f"no finished algorithms job under {str(Path(results_dir) / 'algorithms')!r}")
    calm = [r for r in results if not r["job"]["config"].startswith(f"{COMPARISON_SCENARIO}-")]
    panels_of = [("calm air", calm)] + (
        [(COMPARISON_SCENARIO, [r for r in results if r not in calm])] if len(calm) < len(results) else []
    )
    plt = pyplot()
    figure, panels = plt.subplots(1, len(panels_of), figsize=(6.5 * len(panels_of), 4.5), sharey=True, squeeze=False)
    for axes, (title, rows) in zip(panels[0], panels_of, strict=True):
        for algo in compared_algos():
            _draw_band(axes, [r["evaluations"] for r in rows if r["job"]["algo"] == algo], key, algo, points)
        axes.axhline(GUIDANCE_TARGET, color="gray", linestyle=":", linewidth=1)
        axes.set_ylim(0.0, 1.0)  # a score; the bands of two seeds reach far beyond it
        axes.set_title(title)
        axes.set_xlabel(label)
        axes.grid(alpha=0.3)
        axes.legend(fontsize=8)
    panels[0][0].set_ylabel("evaluation score (200 fires)")
    figure.suptitle(f"Every algorithm with its tuned preset: evaluation score against {ALGORITHMS_AXES[x][1].split(' (')[0]}")
    figure.tight_layout()
    return save_figure(figure, path)


def _matches(job: dict[str, Any], n_drones: int, match: dict[str, Any]) -> bool:
    env = job["env_kwargs"]
    if env.get("n_drones") != n_drones or job.get("algo", "dqn") != match["algo"]:
        return False
    if match["algo"] == "baseline":
        return bool(job.get("policy") == match["policy"])
    return bool(env.get("help_feature", True) == match["help_feature"])


def plot_transfer(results: Any, path: str | os.PathLike, model: str | None = None) -> Path:
    """Draw the transfer matrix: a model's score minus the full-map oracle's at each grid and team size; write a PNG.

    ``results`` is what :func:`~sb3_wildfire.experiments.transfer.run_transfer` returns, its ``results.json``
    or the experiments folder holding ``transfer/``; ``model`` is the label of the model drawn (default: the
    first). Cells where the model beats the oracle are blue, where it trails red; each cell is written with
    its difference, and the grid and team the shipped models were trained on (32, 5) are outlined.
    """
    results = load_transfer(results)
    models = [label for label in results.get("models", {}) if label not in BASELINES]
    if not models:
        raise ValueError("the transfer results hold no model")
    model = models[0] if model is None else model
    if model not in models:
        raise ValueError(f"`model` must be one of the results' models {models}, got {model!r}")
    grids = sorted({cell["grid_size"] for cell in results["cells"]})
    teams = sorted({cell["n_drones"] for cell in results["cells"]})
    difference = score_matrix(results, model, "full-map oracle")
    plt = pyplot()
    figure, axes = plt.subplots(figsize=(7, 5.5))
    bound = max(float(np.nanmax(np.abs(difference))) if np.isfinite(difference).any() else 0.0, 0.01)
    image = axes.imshow(difference, cmap="RdBu", vmin=-bound, vmax=bound, origin="lower", aspect="auto")
    for row, column in np.ndindex(difference.shape):
        value = float(difference[row, column])
        if np.isfinite(value):
            colour = "white" if abs(value) > 0.6 * bound else "black"  # legible on the darkest cells
            axes.text(column, row, f"{round(value, 3) + 0.0:+.3f}", ha="center", va="center", fontsize=8, color=colour)
    if 32 in grids and 5 in teams:
        axes.add_patch(plt.Rectangle((teams.index(5) - 0.5, grids.index(32) - 0.5), 1, 1, fill=False, linewidth=2))
    axes.set_xticks(range(len(teams)), [str(n) for n in teams])
    axes.set_yticks(range(len(grids)), [str(n) for n in grids])
    axes.set_xlabel("drones")
    axes.set_ylabel("grid size")
    figure.colorbar(image, ax=axes, label="score minus the full-map oracle's")
    axes.set_title(f"{model} on every forest and team ({results['episodes']} fires per cell)")
    figure.tight_layout()
    return save_figure(figure, path)
