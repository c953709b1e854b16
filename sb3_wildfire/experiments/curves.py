"""Learning curves of training runs: Fig. 3 of one run (``curves``) and runs compared by algorithm (``compare``)."""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from sb3_wildfire.common.validation import check_choice, check_int
from sb3_wildfire.evaluation import mean_ci
from sb3_wildfire.experiments.drawing import pyplot, save_figure
from sb3_wildfire.runs import CONFIG, elapsed_seconds, load_evaluations, read_run_config

__all__ = ["COMPARE_AXES", "compare_curves", "fire_series", "plot_compare", "plot_curves", "run_folders"]

#: The x axes of :func:`plot_compare`: the key of ``evaluations.npz`` each reads, and its label.
COMPARE_AXES = {
    "fires": ("fires_trained", "fires trained"),
    "timesteps": ("timesteps", "timesteps"),
    "seconds": ("train_seconds", "training time (s, wall clock, evaluations not counted)"),
}


def plot_curves(run_dir: str | os.PathLike, output: str | os.PathLike) -> list[Path]:
    """Draw Fig. 3 from a training run's event files.

    Total reward (team return) and each reward component (every ``wildfire/reward_<name>`` tag of the run, the
    built-in ones first) with moving averages over 100 and 500 fires,
    and score x 10, over the first 1,000 and the first 10,000 fires (``curves_1000.png``,
    ``curves_10000.png``; a shorter run draws all of its fires and says how many). Return the files written.

    A figure needs at least as many fires as its moving average (100 for ``curves_1000.png``, 500 for
    ``curves_10000.png``): with fewer it would have no line, so it is not written, with a ``UserWarning``
    saying how many fires the run has (a run of fewer than 100 fires writes nothing).
    Needs matplotlib (the ``experiments`` extra).
    """
    plt = pyplot()
    values = fire_series(run_dir)
    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    from sb3_wildfire.callbacks.metrics import METRIC_TAGS  # deferred: the callbacks import SB3

    prefix = "wildfire/reward_"
    builtin = [tag for tag in METRIC_TAGS if tag.startswith(prefix)]
    component_tags = builtin + sorted(tag for tag in values if tag.startswith(prefix) and tag not in builtin)
    curves = [
        ("wildfire/team_return", "total reward", 1.0),
        *((tag, tag.removeprefix(prefix), 1.0) for tag in component_tags),
        ("wildfire/score", "score x 10", 10.0),
    ]
    written = []
    n_fires = len(values["wildfire/score"])
    for limit, window, name in ((1000, 100, "curves_1000.png"), (10_000, 500, "curves_10000.png")):
        if n_fires < window:
            warnings.warn(
                f"{name} not written: its moving average takes {window} fires and {str(run_dir)!r} has {n_fires}",
                UserWarning,
                stacklevel=2,
            )
            continue
        figure, axes = plt.subplots(figsize=(8, 4.5))
        for tag, label, factor in curves:
            data = values.get(tag)
            if data is None:
                continue
            data = data[:limit] * factor
            if len(data) >= window:
                smooth = np.convolve(data, np.ones(window) / window, mode="valid")
                axes.plot(np.arange(window, len(data) + 1), smooth, label=label)
        n = min(len(values["wildfire/score"]), limit)
        axes.set_xlabel("fire (episode)")
        axes.set_title(f"Reward and score, moving average of {window} fires ({n} fires)")
        axes.legend()
        axes.grid(alpha=0.3)
        figure.tight_layout()
        written.append(save_figure(figure, output / name))
    return written


def fire_series(run_dir: str | os.PathLike) -> dict[str, np.ndarray]:
    """Return each ``wildfire/*`` tag of a run's event files as one value per fire, in fire order.

    Each point's fire is the ``wildfire/fires`` point written with it (points are stepped by the
    timestep); event files of version 0.2 and earlier, whose per-fire points were stepped by the fire,
    are read too. Where a resumed run logged a fire twice, the later point is kept.
    """
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator  # deferred: slow to import

    events = sorted(Path(run_dir).rglob("events.out.tfevents.*"))
    if not events:
        raise FileNotFoundError(f"no TensorBoard event file under {str(run_dir)!r}")
    series: dict[str, list[tuple[int, float]]] = {}
    for file in events:
        accumulator = EventAccumulator(str(file), size_guidance={"scalars": 0})
        accumulator.Reload()
        tags = [tag for tag in accumulator.Tags()["scalars"] if tag.startswith("wildfire/")]
        # 0.2 and earlier: the per-fire points stepped by fire, wildfire/fires from SB3's logger (one per dump)
        fires = [int(e.value) for e in accumulator.Scalars("wildfire/fires")] if "wildfire/fires" in tags else []
        if "wildfire/score" in tags and len(fires) != len(accumulator.Scalars("wildfire/score")):
            fires = []
        for tag in tags:
            points = accumulator.Scalars(tag)
            if fires and len(points) != len(fires):
                continue  # not one point per fire
            numbers = fires if fires else [e.step for e in points]
            series.setdefault(tag, []).extend(zip(numbers, (e.value for e in points), strict=True))
    if "wildfire/score" not in series:
        raise ValueError(f"{str(run_dir)!r} has no wildfire/* points: train with WildfireMetricsCallback")
    return {tag: np.array([value for _, value in sorted(dict(points).items())]) for tag, points in series.items()}


def run_folders(paths: str | os.PathLike | list[str | os.PathLike] | tuple[str | os.PathLike, ...]) -> list[Path]:
    """Return the run folders (those with a ``config.json``) ``paths`` name, each a run or a folder holding runs.

    A folder holding runs gives those directly in it, sorted by name, or, where none is, those one level
    further down (a sweep's ``runs/<job>/<ALGO_N>``). A path that is neither raises ``FileNotFoundError``
    naming it.
    """
    folders: list[Path] = []
    for path in map(Path, [paths] if isinstance(paths, (str, os.PathLike)) else paths):
        if (path / CONFIG).is_file():
            folders.append(path)
            continue
        runs = sorted(child for child in path.iterdir() if (child / CONFIG).is_file()) if path.is_dir() else []
        if not runs and path.is_dir():
            below = (run for child in path.iterdir() if child.is_dir() for run in child.iterdir())
            runs = sorted(run for run in below if (run / CONFIG).is_file())
        if not runs:
            raise FileNotFoundError(f"{str(path)!r} is not a run folder (no {CONFIG}), nor a folder holding run folders")
        folders.extend(runs)
    if not folders:
        raise ValueError("`run_dirs` is empty: give at least one run folder")
    return list(dict.fromkeys(folders))


def _evaluation_curve(run_dir: Path, key: str) -> tuple[np.ndarray, np.ndarray]:
    """Return the x values (``key`` of ``evaluations.npz``) and the mean evaluation scores of a run."""
    path = run_dir / "eval" / "evaluations.npz"
    if not path.is_file():
        raise FileNotFoundError(f"run {str(run_dir)!r} has no evaluations ({str(path)!r}): train it with eval_freq > 0")
    try:
        history = load_evaluations(path)
        if not history:
            raise ValueError("it holds no evaluation")
        if key == "train_seconds":  # the evaluations' own seconds taken out, where recorded
            evaluating = np.cumsum([float(record.get("eval_seconds", 0.0)) for record in history])
            x = list(np.asarray(elapsed_seconds(history)) - evaluating)
        else:
            x = [float(record[key]) for record in history]
    except (ValueError, KeyError, OSError) as error:
        raise ValueError(f"run {str(run_dir)!r}: cannot read {str(path)!r} ({error})") from error
    order = np.argsort(x, kind="stable")
    return np.asarray(x)[order], np.array([record["score_mean"] for record in history])[order]


def compare_curves(
    run_dirs: str | os.PathLike | list[str | os.PathLike] | tuple[str | os.PathLike, ...], x: str = "fires", points: int = 60
) -> dict[str, dict[str, Any]]:
    """Return what :func:`plot_compare` draws: for each algorithm, in the order of its first run, its curve.

    Each curve is a dict: ``x`` (the common grid), ``mean`` (the mean score over the algorithm's runs at
    each grid point), ``ci95`` (the half-width of the 95% band, Student t; ``None`` with one run) and
    ``runs`` (its run folders).
    """
    check_choice("x", x, COMPARE_AXES)
    check_int("points", points, 2)
    key = COMPARE_AXES[x][0]
    runs: dict[str, list[tuple[Path, np.ndarray, np.ndarray]]] = {}
    settings: dict[str, set[str]] = {}  # the preset and env of each algorithm's runs
    for run_dir in run_folders(run_dirs):
        config = read_run_config(run_dir)
        runs.setdefault(config.algo, []).append((run_dir, *_evaluation_curve(run_dir, key)))
        settings.setdefault(config.algo, set()).add(json.dumps([config.preset, config.env_kwargs], sort_keys=True))
    mixed = sorted(algo for algo, seen in settings.items() if len(seen) > 1)
    if mixed:
        raise ValueError(
            f"the runs of {mixed} differ in preset or environment: a band averages seeds of one setting; plot each "
            "setting's runs apart"
        )
    curves = {}
    for algo, group in runs.items():
        low, top = max(xs[0] for _, xs, _ in group), min(xs[-1] for _, xs, _ in group)
        grid = np.linspace(low, top, points) if top > low else np.array([top])
        values = np.array([np.interp(grid, xs, scores) for _, xs, scores in group])
        half = np.array([mean_ci(column)[1] for column in values.T]) if len(group) > 1 else None
        curves[algo] = {"x": grid, "mean": values.mean(axis=0), "ci95": half, "runs": [run_dir for run_dir, _, _ in group]}
    return curves


def plot_compare(
    run_dirs: str | os.PathLike | list[str | os.PathLike] | tuple[str | os.PathLike, ...],
    path: str | os.PathLike,
    x: str = "fires",
    points: int = 60,
) -> Path:
    """Draw the evaluation score of several runs, one line per algorithm, and write it as PNG to ``path``.

    ``run_dirs`` are run folders or folders holding them (:func:`run_folders`); each run's algorithm comes from
    its ``config.json``. A line is the mean over an algorithm's runs (its seeds) of their evaluation scores
    (``eval/evaluations.npz``), interpolated linearly on a common grid of ``points`` values of ``x``, from the
    latest first evaluation of its runs to the earliest last one, with a 95% band over them (Student t, as
    :func:`~sb3_wildfire.evaluation.mean_ci`) when it has two or more; the legend says
    ``"ALGO (n seeds)"`` (:func:`compare_curves` returns the numbers). ``x`` is ``"fires"`` (training
    fires), ``"timesteps"`` or ``"seconds"`` (the wall-clock seconds of training, over a run's resumes:
    :func:`~sb3_wildfire.runs.elapsed_seconds`, less the evaluations' own seconds where the file records
    them). A folder that is not a run, or a run without evaluations,
    raises an error naming it. Written atomically. Needs matplotlib (the ``experiments`` extra).
    """
    curves = compare_curves(run_dirs, x, points)
    label = COMPARE_AXES[x][1]
    plt = pyplot()
    figure, axes = plt.subplots(figsize=(8, 4.5))
    for algo, curve in curves.items():
        n = len(curve["runs"])
        style = {"marker": "o"} if len(curve["x"]) == 1 else {}
        line = axes.plot(curve["x"], curve["mean"], label=f"{algo} ({n} seed{'s' * (n > 1)})", **style)[0]
        if curve["ci95"] is not None:
            low, high = curve["mean"] - curve["ci95"], curve["mean"] + curve["ci95"]
            axes.fill_between(curve["x"], low, high, color=line.get_color(), alpha=0.2)
    axes.set_xlabel(label)
    axes.set_ylabel("evaluation score (mean over its fires)")
    axes.set_title(f"Evaluation score against {label}: mean and 95% band over seeds")
    axes.legend()
    axes.grid(alpha=0.3)
    figure.tight_layout()
    return save_figure(figure, path)
