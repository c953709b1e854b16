"""Transfer: one policy scored on every forest size and team size, beside the heuristics on the same fires.

``sb3-wildfire experiment transfer`` scores, at each cell of :data:`GRID_SIZES` x :data:`TEAM_SIZES`, the
model(s) given (by default the shipped calm model, trained on grid 32 with 5 drones), the local greedy, the
full-map oracle and the coordinated full-map heuristic, all on the same fires (one seed for every cell and
policy). Parameter sharing lets one network act for any number of drones; a model whose observation scale
is grid-relative acts with its offsets in units of half the cell's grid
(:func:`~sb3_wildfire.algos.torch_layers.rescale_for`). Every fire runs under the env's ``max_cycles`` (500 steps
whatever the grid): each cell records the fraction of its fires cut there.

Each cell is written to ``OUTPUT/transfer/results.json`` as soon as it is scored, so a stopped run goes on
where it stopped (a model's cells are kept while its file's sha256 is the one recorded; a label given another
file is scored again, the earlier results copied to ``results.json.previous-N`` first); :func:`transfer_table`
tabulates the results and :func:`~sb3_wildfire.experiments.figures.plot_transfer` draws the heatmap of a
model's score minus the oracle's.
"""

from __future__ import annotations

import csv
import hashlib
import io
import os
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from sb3_wildfire.algos import recorded_env_kwargs
from sb3_wildfire.common.files import atomic_write, open_regular, write_json
from sb3_wildfire.common.validation import check_int, check_seed
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.evaluation import EVAL_SEED, check_episodes, evaluate
from sb3_wildfire.evaluation.baselines import evaluate_baseline
from sb3_wildfire.experiments.results import load_results_file
from sb3_wildfire.runs.model_files import load_model
from sb3_wildfire.runs.pretrained import PRETRAINED_MODELS, pretrained_model_path

__all__ = [
    "BASELINES",
    "GRID_SIZES",
    "OWN_KEYWORDS",
    "RESULTS_FIELDS",
    "SHIPPED_MODEL",
    "TEAM_SIZES",
    "load_transfer",
    "parse_model_labels",
    "run_transfer",
    "score_matrix",
    "transfer_csv",
    "transfer_table",
]

#: The grid sizes of the matrix (the shipped models were trained on 32).
GRID_SIZES = (16, 24, 32, 48, 64, 96, 128)
#: The team sizes of the matrix (the shipped models were trained with 5 drones).
TEAM_SIZES = (1, 2, 3, 5, 8, 12, 20)
#: The heuristics scored at every cell, by label.
BASELINES = {"local greedy": "greedy", "full-map oracle": "oracle", "coordinated full map": "coordinated"}
#: The label of the shipped calm model, scored when no model is given.
SHIPPED_MODEL = "shipped calm model"
#: The fields of the transfer results that the tables and figures read
#: (:func:`~sb3_wildfire.experiments.results.check_fields`).
RESULTS_FIELDS: dict[str, Any] = {
    "episodes": "int",
    "seed": "int",
    "models?": "dict",
    "cells": [{"grid_size": "int", "n_drones": "int", "policy": "str", "score_mean": "number", "score_ci95": "number"}],
}
#: The env keywords each model plays with as it was trained (read from its record): they change what its
#: drones observe, never the fires, so every policy of a cell still plays the same fires.
OWN_KEYWORDS = ("help_feature",)


def _check_sizes(name: str, sizes: Sequence[int], least: int) -> tuple[int, ...]:
    sizes = tuple(check_int(name, size, least) for size in sizes)
    if not sizes or len(set(sizes)) != len(sizes):
        raise ValueError(f"`{name}` must be distinct sizes, at least one, got {list(sizes)}")
    return sizes


def _check_cells(grids: Sequence[int], teams: Sequence[int]) -> None:
    """Raise ``ValueError`` naming ``grid_sizes`` or ``team_sizes`` for a size no env takes, before any scoring."""
    for name, key, sizes in (("grid_sizes", "grid_size", grids), ("team_sizes", "n_drones", teams)):
        for size in sizes:
            try:
                keywords: dict[str, Any] = {key: size}
                WildfireConfig(**keywords).require_drones()
            except ValueError as error:
                raise ValueError(f"`{name}` holds {size}, which no env takes: {error}") from None


def _sha256(path: Path) -> str:
    """Return the sha256 of the file at ``path``, read in chunks."""
    digest = hashlib.sha256()
    with open_regular(path) as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def parse_model_labels(models: Sequence[str]) -> dict[str, Path]:
    """Return ``LABEL=FILE`` or ``FILE`` arguments (``--model``) by label, a file's stem labelling it when none is given.

    ``FILE`` may name a shipped model, ``pretrained:NAME`` (:data:`~sb3_wildfire.runs.pretrained.PRETRAINED_MODELS`).
    """
    labelled: list[tuple[str | None, Path]] = []
    for argument in models:
        label, sep, path = str(argument).rpartition("=")
        if sep and not label:
            raise ValueError(f"`models` must be FILE or LABEL=FILE, got {argument!r}")
        if path.startswith("pretrained:"):
            location = pretrained_model_path(path.removeprefix("pretrained:"))
        else:
            location = Path(path)
        labelled.append((label or None, location))
    stems = [path.stem for _, path in labelled]
    if len(set(stems)) != len(stems):  # two best_model.zip: name them by their folders
        stems = [str(path.with_suffix("")) for _, path in labelled]
    named = [label or stem for (label, _), stem in zip(labelled, stems, strict=True)]
    if len(set(named)) != len(named):
        raise ValueError(f"`models` must have distinct labels, got {named}")
    return {label: path for label, (_, path) in zip(named, labelled, strict=True)}


def _model_labels(models: Mapping[str, str | os.PathLike] | Sequence[str | os.PathLike] | None) -> dict[str, Path]:
    """Return the models to score by label: the shipped calm model by default, a file's stem for a path."""
    if models is None:
        return {SHIPPED_MODEL: pretrained_model_path()}
    if not isinstance(models, Mapping):
        models = parse_model_labels([str(path) for path in models])
    if not models:
        raise ValueError("`models` must name at least one model, got none")
    clash = sorted(set(models) & set(BASELINES))
    if clash:
        raise ValueError(f"`models` labels must differ from the baselines' {list(BASELINES)}, got {clash}")
    return {str(label): Path(path) for label, path in models.items()}


def run_transfer(
    output: str | os.PathLike,
    episodes: int = 500,
    *,
    models: Mapping[str, str | os.PathLike] | Sequence[str | os.PathLike] | None = None,
    grid_sizes: Sequence[int] = GRID_SIZES,
    team_sizes: Sequence[int] = TEAM_SIZES,
    seed: int = EVAL_SEED,
    verbose: int = 1,
) -> dict[str, Any]:
    """Score every model and baseline at every cell on ``episodes`` fires of ``seed``; return the results.

    The results (``{"episodes", "seed", "models", "cells": [{"grid_size", "n_drones", "policy",
    "score_mean", "score_ci95", "episode_length_mean", "capped_fraction"}]}``) are kept in
    ``OUTPUT/transfer/results.json``, written after each cell; cells already there for the same ``episodes``
    and ``seed`` are not scored again, a model's while its file's sha256 is the one recorded (a label given
    another file is scored again, after the earlier results are copied to ``results.json.previous-N``).

    :param output: the experiments folder (the results go to ``OUTPUT/transfer/``)
    :param episodes: fires per cell and policy
    :param models: the models to score: paths (labelled by their file's stem, or given as ``LABEL=FILE``;
        ``pretrained:NAME`` names a shipped model) or labels to paths; by default the shipped calm model
        (:data:`SHIPPED_MODEL`). Each plays with its own :data:`OWN_KEYWORDS` as it was trained (a model
        trained without the help feature is scored without it)
    :param grid_sizes: the grid sizes (rows of the table)
    :param team_sizes: the numbers of drones (columns of the table)
    :param seed: seed of the fires, the same at every cell
    :param verbose: 1: print each cell's score as it is done
    """
    from sb3_wildfire.algos.torch_layers import ScaledObservation

    episodes = check_episodes(episodes)
    seed = int(check_seed("seed", seed, optional=False))  # type: ignore[arg-type]
    grids, teams = _check_sizes("grid_sizes", grid_sizes, 1), _check_sizes("team_sizes", team_sizes, 1)
    _check_cells(grids, teams)  # every size, before the first cell is scored
    paths = _model_labels(models)
    loaded = {label: load_model(path) for label, path in paths.items()}  # every file checked before any scoring
    own = {label: _own_keywords(recorded_env_kwargs(model)) for label, model in loaded.items()}
    digests = {label: _sha256(path) for label, path in paths.items()}
    results_file = Path(output) / "transfer" / "results.json"
    results: dict[str, Any] = {"episodes": episodes, "seed": seed, "cells": []}
    if results_file.is_file():
        kept = load_transfer(results_file)
        if (kept.get("episodes"), kept.get("seed")) == (episodes, seed):
            results = kept
    changed = [label for label in paths if _has_cells(results, label) and _recorded_sha256(results, label) != digests[label]]
    if changed:  # a label now names another file (or one whose file was not recorded): its cells are scored again
        kept_copy = _keep_previous(results_file)
        warnings.warn(
            f"the transfer results of {changed} were scored from another model file (sha256): scored again, the "
            f"earlier results kept in {str(kept_copy)!r}",
            stacklevel=2,
        )
        results["cells"] = [cell for cell in results["cells"] if cell["policy"] not in changed]
    shipped = {pretrained_model_path(name) for name in PRETRAINED_MODELS}
    results["models"] = {
        label: {
            "path": path.name if path in shipped else str(path),  # the package's own file: where it lies says nothing
            "sha256": digests[label],
            "grid_relative": any(
                isinstance(module, ScaledObservation) and module.grid_relative for module in loaded[label].policy.modules()
            ),
            "env_kwargs": own[label],
        }
        for label, path in paths.items()
    }
    done = {(cell["grid_size"], cell["n_drones"], cell["policy"]) for cell in results["cells"]}
    for grid_size in grids:
        for n_drones in teams:
            env_kwargs: dict[str, Any] = {"grid_size": grid_size, "n_drones": n_drones}
            for policy in (*loaded, *BASELINES):
                if (grid_size, n_drones, policy) in done:
                    continue
                if policy in BASELINES:
                    scored = evaluate_baseline(BASELINES[policy], episodes, seed=seed, **env_kwargs)
                else:
                    with warnings.catch_warnings():  # another grid and team than in training: the transfer measured
                        warnings.filterwarnings("ignore", "the model was trained on")
                        warnings.filterwarnings("ignore", "the model's observation scale is grid-relative")
                        scored = evaluate(loaded[policy], episodes, seed=seed, **env_kwargs, **own[policy])
                cap = WildfireConfig(**env_kwargs).max_cycles
                cell = {"grid_size": grid_size, "n_drones": n_drones, "policy": policy}
                cell.update(
                    score_mean=scored.mean_score,
                    score_ci95=scored.score_ci95,
                    episode_length_mean=float(scored.lengths.mean()),
                    capped_fraction=float(np.mean(scored.lengths >= cap)),
                )
                results["cells"].append(cell)
                results_file.parent.mkdir(parents=True, exist_ok=True)
                write_json(results_file, results)
                if verbose:
                    print(f"grid {grid_size} x {n_drones} drones, {policy}: {scored.mean_score:.3f} ± {scored.score_ci95:.3f}")
    write_json(results_file, results)
    return results


def _recorded_sha256(results: Mapping[str, Any], label: str) -> str | None:
    """Return the sha256 the results record for ``label``'s model file (``None``: none recorded)."""
    model = results.get("models", {}).get(label)
    return model.get("sha256") if isinstance(model, dict) else None


def _has_cells(results: Mapping[str, Any], label: str) -> bool:
    return any(cell["policy"] == label for cell in results["cells"])


def _keep_previous(results_file: Path) -> Path:
    """Copy ``results_file`` to ``results.json.previous-N`` (the first free N) before cells are dropped; return the copy."""
    index = 1
    while os.path.lexists(f"{results_file}.previous-{index}"):
        index += 1
    copy = Path(f"{results_file}.previous-{index}")
    text = results_file.read_text()
    atomic_write(copy, lambda tmp: tmp.write_text(text))
    return copy


def _own_keywords(trained: Mapping[str, Any] | None) -> dict[str, Any]:
    """Return the :data:`OWN_KEYWORDS` a model was trained with (none for a model without a record)."""
    return {key: trained[key] for key in OWN_KEYWORDS if trained is not None and key in trained}


def load_transfer(results: Mapping[str, Any] | str | os.PathLike) -> dict[str, Any]:
    """Return the transfer results: ``results`` itself, or read from a ``results.json`` or the experiments folder.

    A file that does not hold transfer results (:data:`RESULTS_FIELDS`: half-written, crafted) raises
    ``ValueError`` naming it; nothing is written over it.
    """
    if isinstance(results, Mapping):
        return dict(results)
    path = Path(results)
    if path.is_dir():
        path = path / "transfer" / "results.json"
    if not path.is_file():
        raise FileNotFoundError(f"no transfer results at {str(path)!r}: run `sb3-wildfire experiment transfer` first")
    return load_results_file(path, RESULTS_FIELDS, "transfer results")


def _axes(results: Mapping[str, Any]) -> tuple[list[int], list[int], list[str]]:
    """Return the grid sizes, team sizes and policies of the results, in order."""
    cells = results["cells"]
    grids = sorted({cell["grid_size"] for cell in cells})
    teams = sorted({cell["n_drones"] for cell in cells})
    policies = [*results.get("models", {}), *BASELINES]
    policies += [policy for policy in dict.fromkeys(cell["policy"] for cell in cells) if policy not in policies]
    return grids, teams, policies


def score_matrix(results: Mapping[str, Any], policy: str, minus: str | None = None) -> np.ndarray:
    """Return ``policy``'s mean scores as a grid-by-team array (NaN where not scored), less ``minus``'s."""
    grids, teams, _ = _axes(results)
    matrix = np.full((len(grids), len(teams)), np.nan)
    for cell in results["cells"]:
        if cell["policy"] == policy:
            matrix[grids.index(cell["grid_size"]), teams.index(cell["n_drones"])] = cell["score_mean"]
    return matrix - score_matrix(results, minus) if minus is not None else matrix


def transfer_table(results: Mapping[str, Any] | str | os.PathLike) -> str:
    """Return the results as markdown: each policy's scores (rows: grids, columns: drones), then each model less the oracle."""
    results = load_transfer(results)
    grids, teams, policies = _axes(results)
    header = "| grid | " + " | ".join(f"{n} drones" if n > 1 else "1 drone" for n in teams) + " |"
    rule = "|---:|" + "---:|" * len(teams)
    blocks = []
    oracle = "full-map oracle"
    tables = [(policy, score_matrix(results, policy), "{:.3f}") for policy in policies]
    tables += [(f"{p} - {oracle}", score_matrix(results, p, oracle), "{:+.3f}") for p in policies if p not in BASELINES]
    for title, matrix, form in tables:
        texts = [
            ["" if np.isnan(value) else form.format(round(value, 3) + 0.0) for value in row] for row in matrix
        ]  # no -0.000
        rows = [f"| {grid} | " + " | ".join(row) + " |" for grid, row in zip(grids, texts, strict=True)]
        caption = f"**{title}** ({results['episodes']} fires per cell, seed {results['seed']})"
        blocks.append("\n".join([caption, "", header, rule, *rows]))
    return "\n\n".join(blocks)


def transfer_csv(results: Mapping[str, Any] | str | os.PathLike) -> str:
    """Return the results as CSV, one row per cell and policy."""
    results = load_transfer(results)
    keys = ("grid_size", "n_drones", "policy", "score_mean", "score_ci95", "episode_length_mean", "capped_fraction")
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(keys)
    for cell in sorted(results["cells"], key=lambda c: (c["grid_size"], c["n_drones"])):
        writer.writerow([cell.get(key) for key in keys])
    return text.getvalue()
