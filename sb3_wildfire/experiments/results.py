"""A sweep's finished jobs as a Markdown table, and the checks of the results files the tables and figures read."""

from __future__ import annotations

import json
import math
import os
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sb3_wildfire.common.files import UnsafeFileError, open_regular
from sb3_wildfire.common.validation import user_stacklevel
from sb3_wildfire.evaluation import mean_ci
from sb3_wildfire.experiments.sweeps import PAPER_TABLE_I, Job, jobs_for

__all__ = ["RESULT_FIELDS", "check_fields", "load_checked", "load_results", "load_results_file", "summarize"]

#: What each kind of field holds (``"number"``: finite; a kind ending in ``?`` may also be ``null``).
_KINDS: dict[str, Callable[[Any], bool]] = {
    "int": lambda value: isinstance(value, int) and not isinstance(value, bool),
    "number": lambda value: isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value),
    "str": lambda value: isinstance(value, str),
    "bool": lambda value: isinstance(value, bool),
    "dict": lambda value: isinstance(value, dict),
}

#: The fields of a sweep's result that its tables and figures read (a key ending in ``?`` may be absent; a
#: list of one schema: a list of such records).
RESULT_FIELDS: dict[str, Any] = {
    "job": {"config": "str", "seed": "int", "algo": "str", "env_kwargs": "dict", "timesteps": "int", "policy?": "str?"},
    "score_mean": "number",
    "episodes": "int",
    "train_seconds": "number",
    "final_model?": {"score_mean": "number"},
    "to_target?": {
        "reached": "bool",
        "target?": "number",
        "fires?": "number?",
        "timesteps?": "number?",
        "seconds?": "number?",
        "learning_cpu_seconds?": "number?",
    },
    "evaluations?": [
        {
            "timesteps": "number",
            "fires_trained": "number",
            "score_mean": "number",
            "learning_seconds?": "number?",
            "learning_cpu_seconds?": "number?",
        }
    ],
    "updates?": {"gradient_steps": "int"},
    "demo_fires?": "int",
}


def check_fields(record: Any, fields: Any, name: str = "the record") -> None:
    """Raise ``ValueError`` naming the first field of ``record`` that ``fields`` does not allow.

    ``fields`` is a kind (``"int"``, ``"number"``, ``"str"``, ``"bool"``, ``"dict"``; ``?`` at its end: or
    ``null``), a dict of fields (a key ending in ``?`` may be absent; other keys are not checked) or a list of
    one such schema (a list of records).

    :param record: what a JSON file held
    :param fields: what it must hold
    :param name: the record's name in the message
    """
    if isinstance(fields, str):
        kind = fields.removesuffix("?")
        if not (record is None and fields.endswith("?")) and not _KINDS[kind](record):
            shown = repr(record) if len(repr(record)) <= 40 else repr(record)[:40] + "..."
            raise ValueError(f"{name} must be {'an' if kind == 'int' else 'a'} {kind}, got {shown}")
    elif isinstance(fields, list):
        if not isinstance(record, list):
            raise ValueError(f"{name} must be a list, got {type(record).__name__}")
        for index, item in enumerate(record):
            check_fields(item, fields[0], f"{name}[{index}]")
    else:
        if not isinstance(record, dict):
            raise ValueError(f"{name} must be an object, got {type(record).__name__}")
        for key, kind in fields.items():
            field = key.removesuffix("?")
            if field in record:
                check_fields(record[field], kind, f"{name}[{field!r}]" if name != "the record" else f"{field!r}")
            elif not key.endswith("?"):
                raise ValueError(f"{name} lacks {field!r}" if name != "the record" else f"it lacks {field!r}")


def load_checked(
    files: list[Path], check: Callable[[Any], None], stacklevel: int | None = None
) -> list[tuple[Path, dict[str, Any]]]:
    """Return ``(file, record)`` for each of ``files`` that reads as JSON and passes ``check``; warn for the others.

    A file that is not a regular file, is not JSON or fails ``check`` is skipped with a warning naming it and
    what is wrong, so one crafted or half-written file does not stop a table or a figure.
    """
    loaded = []
    for file in files:
        try:
            with open_regular(file, "r") as handle:
                record = json.loads(handle.read())
            check(record)
        except (OSError, UnicodeDecodeError, UnsafeFileError, ValueError) as error:  # JSONDecodeError is a ValueError
            warnings.warn(f"{file} is skipped: {error}", stacklevel=stacklevel or user_stacklevel())
            continue
        loaded.append((file, record))
    return loaded


def load_results_file(path: Path, fields: Any, what: str) -> dict[str, Any]:
    """Return the record of the one results file ``path`` (transfer's, robustness's), or raise ``ValueError`` naming it.

    :param path: the file
    :param fields: what it must hold (:func:`check_fields`)
    :param what: what it holds, for the message
    """
    try:
        with open_regular(path, "r") as handle:
            record = json.loads(handle.read())
        check_fields(record, fields)
    except (UnicodeDecodeError, ValueError) as error:  # JSONDecodeError is a ValueError
        raise ValueError(f"{str(path)!r} does not hold {what} ({error}): move it away or run the experiment again") from None
    return dict(record)


def load_results(experiment: str, output: str | os.PathLike) -> list[dict[str, Any]]:
    """Return every finished job's result of ``experiment`` under ``output``, its job record in today's fields.

    A file that does not hold a result (:data:`RESULT_FIELDS`) is skipped with a warning naming it.
    """
    folder = Path(output) / experiment
    loaded = load_checked(sorted(folder.glob("*.json")), lambda record: check_fields(record, RESULT_FIELDS))
    return [{**result, "job": Job.normalize_record(result["job"])} for _, result in loaded]


def _by_config(experiment: str, results: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    """Group results by configuration, in the sweep's order, each group by seed."""
    order = {job.config: index for index, job in enumerate(jobs_for(experiment, seeds=[0]))}
    by_config: dict[str, list[dict[str, Any]]] = {}
    for result in sorted(results, key=lambda r: (order.get(r["job"]["config"], len(order)), r["job"]["seed"])):
        by_config.setdefault(result["job"]["config"], []).append(result)
    return by_config


def _mean_ci_text(values: list[float], digits: int) -> str:
    if not values:
        return "none"
    mean, half = mean_ci(np.array(values, dtype=float))
    return f"{mean:,.{digits}f}" + (f" ± {half:,.{digits}f}" if len(values) > 1 else "")


def _summarize_guidance(by_config: dict[str, list[dict[str, Any]]]) -> str:
    """Return the ``guidance`` table: scores over the final fires, and the first evaluation at the target score.

    Fires, timesteps and seconds to the target are means (± 95% CI) over the seeds that reached it;
    ``reached`` says how many did. Fires are training fires; the demonstration fires come on top.
    """
    lines = [
        "| configuration | seeds | best model (mean ± 95% CI) | final model | reached | fires to target | "
        "timesteps to target | seconds to target | demo fires |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for config, rows in by_config.items():
        hits = [row["to_target"] for row in rows if row.get("to_target", {}).get("reached")]
        target = rows[0].get("to_target", {}).get("target", "target")
        lines.append(
            f"| {config} | {len(rows)} | {_mean_ci_text([row['score_mean'] for row in rows], 3)} | "
            f"{_mean_ci_text([row['final_model']['score_mean'] for row in rows if 'final_model' in row], 3)} | "
            f"{len(hits)}/{len(rows)} at {target} | {_mean_ci_text([hit['fires'] for hit in hits], 0)} | "
            f"{_mean_ci_text([hit['timesteps'] for hit in hits], 0)} | {_mean_ci_text([hit['seconds'] for hit in hits], 0)} | "
            f"{rows[0].get('demo_fires', 0)} |"
        )
    return "\n".join(lines)


#: The seconds the ``algorithms`` table counts: the learning's CPU seconds (whatever else ran on the machine).
SECONDS = "learning_cpu_seconds"


def _last_train_seconds(row: dict[str, Any]) -> float | None:
    seconds = [e.get(SECONDS) for e in row.get("evaluations", [])]
    return seconds[-1] if seconds and seconds[-1] is not None else None


def _best_by(row: dict[str, Any], seconds: float) -> float | None:
    """Return the best evaluation score of ``row``'s run within ``seconds`` of learning (``None``: none by then)."""
    scores = [e["score_mean"] for e in row.get("evaluations", []) if (e.get(SECONDS) or 0) <= seconds]
    return max(scores) if scores else None


def _by_budget_text(scores: list[float | None], budget: float | None) -> str:
    if budget is None:
        return ""
    return f"{_mean_ci_text([score if score is not None else 0.0 for score in scores], 3)} (T = {budget:.0f})"


def _summarize_algorithms(by_config: dict[str, list[dict[str, Any]]]) -> str:
    """Return the ``algorithms`` table: best and final model, the first evaluation at the target, updates, equal time.

    "learning s" are the CPU seconds of a job's process with the evaluations' taken out (one torch thread per
    job: the wall-clock of a job alone on a core, whatever else ran beside it). "by T s" is the best
    evaluation each run had within T learning seconds (0 for a run with no evaluation by then), T being, per
    weather, the shortest mean learning time of a configuration that reached 0.90 in at least half of its
    seeds (the median of the mean learning times where none did): the score at equal time. Baselines fill the
    best-model column only.
    """
    lines = [
        "| configuration | seeds | best model (mean ± 95% CI) | final model | reached 0.90 | fires to 0.90 | "
        "learning s to 0.90 | gradient steps | learning s | by T s (equal time) |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]

    def weather(rows: list[dict[str, Any]]) -> str:
        return json.dumps(rows[0]["job"].get("env_kwargs", {}), sort_keys=True)

    # per weather, the equal-time budget: the shortest mean learning time of a configuration that reached the
    # target in at least half of its seeds (without one, the median of the configurations' mean learning times)
    reaching: dict[str, list[float]] = {}
    every: dict[str, list[float]] = {}
    for rows in by_config.values():
        times = [t for t in (_last_train_seconds(row) for row in rows) if t is not None]
        if rows[0]["job"]["algo"] == "baseline" or not times:
            continue
        every.setdefault(weather(rows), []).append(float(np.mean(times)))
        if 2 * sum(bool(row.get("to_target", {}).get("reached")) for row in rows) >= len(rows):
            reaching.setdefault(weather(rows), []).append(float(np.mean(times)))
    budgets = {key: min(reaching[key]) if key in reaching else float(np.median(times)) for key, times in every.items()}
    for config, rows in by_config.items():
        best = _mean_ci_text([row["score_mean"] for row in rows], 3)
        if rows[0]["job"]["algo"] == "baseline":
            lines.append(f"| {config} | {len(rows)} | {best} | | | | | | | |")
            continue
        hits = [row["to_target"] for row in rows if row.get("to_target", {}).get("reached")]
        budget = budgets.get(weather(rows))
        by_budget = [] if budget is None else [_best_by(row, budget) for row in rows]
        times = [t for t in (_last_train_seconds(row) for row in rows) if t is not None]
        lines.append(
            f"| {config} | {len(rows)} | {best} | "
            f"{_mean_ci_text([row['final_model']['score_mean'] for row in rows if 'final_model' in row], 3)} | "
            f"{len(hits)}/{len(rows)} | {_mean_ci_text([hit['fires'] for hit in hits], 0)} | "
            f"{_mean_ci_text([hit[SECONDS] for hit in hits if hit.get(SECONDS) is not None], 0)} | "
            f"{_mean_ci_text([row['updates']['gradient_steps'] for row in rows if 'updates' in row], 0)} | "
            f"{_mean_ci_text(times, 0)} | {_by_budget_text(by_budget, budget)} |"
        )
    return "\n".join(lines)


def summarize(experiment: str, output: str | os.PathLike) -> str:
    """Return a Markdown table of ``experiment``'s finished jobs under ``output``.

    Per configuration (in the sweep's order), the mean over seeds of each model's final
    score (over its ``final_episodes`` fires), its 95% CI over seeds (Student t; none with one seed), the
    seeds done, and (ablation) the paper's number. A baseline's interval is over its policy's seeds (the
    ``none`` baseline draws no random numbers, so its interval is 0). ``guidance`` and ``algorithms`` have their
    own tables (:func:`_summarize_guidance`, :func:`_summarize_algorithms`).
    """
    by_config = _by_config(experiment, load_results(experiment, output))
    if experiment == "guidance":
        return _summarize_guidance(by_config)
    if experiment == "algorithms":
        return _summarize_algorithms(by_config)
    lines = [
        "| configuration | seeds | score (mean ± 95% CI over seeds) | per seed | fires scored per model | train s (mean) |"
        + (" paper |" if experiment == "ablation" else ""),
        "|---|---:|---:|---|---:|---:|" + ("---:|" if experiment == "ablation" else ""),
    ]
    for config, rows in by_config.items():
        scores = np.array([row["score_mean"] for row in rows])
        mean, half = mean_ci(scores)
        per_seed = ", ".join(f"{row['score_mean']:.3f}" for row in sorted(rows, key=lambda r: r["job"]["seed"]))
        line = (
            f"| {config} | {len(rows)} | {mean:.3f}{f' ± {half:.3f}' if len(rows) > 1 else ''} | {per_seed} | "
            f"{rows[0]['episodes']} | "
            f"{np.mean([row['train_seconds'] for row in rows]):.0f} |"
        )
        if experiment == "ablation":
            env = rows[0]["job"]["env_kwargs"]
            line += f" {PAPER_TABLE_I[(env['help_feature'], env['log_temperature'])]:.2f} |"
        lines.append(line)
    return "\n".join(lines)
