"""The paper's experiments as sweeps of independent, resumable jobs: ``sb3-wildfire experiment NAME``.

Each job trains one model (:func:`sb3_wildfire.train.train`, the eval callback keeping the best of its
200-fire evaluations), then scores that model on ``final_episodes`` fresh fires (seed :data:`FINAL_SEED`,
not the selection fires' seed, so the figure carries no selection bias) and writes
``<output>/<experiment>/<job>.json``; a baseline job (``algo="baseline"``) trains nothing and scores the
baseline policy on fires of the same seed. A job whose JSON exists is skipped, so an interrupted sweep
resumes where it stopped. Jobs run in parallel processes (``workers``), or spread over machines through an
Optuna storage: every worker started with the same storage takes the next job of a grid over the jobs'
names (configuration x seed).

Experiments: ``ablation`` (Table I: help x log), ``drones`` (Fig. 5b: 1 to 8 drones, help on and off;
:func:`plot_drones` draws it), ``algorithms`` (MADQN against PPO, A2C and QR-DQN at an equal budget, and
the baselines), and ``curves`` (Fig. 3 from one training run's event files, see :func:`plot_curves`).
"""

from __future__ import annotations

import dataclasses
import json
import os
import socket
import time
from collections.abc import Iterable
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_wildfire.evaluation import mean_ci

if TYPE_CHECKING:
    from sb3_wildfire.evaluation import EvaluationResult

__all__ = [
    "DRONE_SLOTS",
    "EXPERIMENTS",
    "FINAL_SEED",
    "PAPER_TABLE_I",
    "Job",
    "jobs_for",
    "load_results",
    "plot_curves",
    "plot_drones",
    "run_job",
    "run_jobs",
    "run_jobs_on_storage",
    "summarize",
]

EXPERIMENTS = ("ablation", "drones", "algorithms", "curves")

#: The paper's Table I, keyed by (help_feature, log_temperature).
PAPER_TABLE_I = {(True, True): 0.90, (True, False): 0.77, (False, True): 0.88, (False, False): 0.65}
#: Drone slots per vector step in the ``drones`` sweep (8 forests x 5 drones, as in the other sweeps).
DRONE_SLOTS = 40
#: Seed of the fires each job's final model is scored on (selection used the evaluation seed).
FINAL_SEED = 2_000_003


@dataclasses.dataclass(frozen=True)
class Job:
    """One training run of a sweep and its final evaluation.

    :param experiment: the sweep (``ablation``, ``drones`` or ``algorithms``), the folder of its results
    :param config: the configuration's name; with ``seed``, the job's :attr:`name`
    :param seed: seed of the model and the training fires (of the policy, for a baseline)
    :param algo: one of :data:`sb3_wildfire.train.ALGORITHMS`, or ``"baseline"``: no training, the policy
        ``preset`` scored on the final fires
    :param preset: the hyperparameter preset (``tuned`` or ``paper``); for a baseline, its name (one of
        :data:`sb3_wildfire.baselines.BASELINES`)
    :param env_kwargs: environment keywords (:class:`~sb3_wildfire.config.WildfireConfig`)
    :param timesteps: training budget, one timestep per drone per step (unused by a baseline)
    :param n_envs: forests stepped together in training (unused by a baseline)
    :param final_episodes: fires the final model (or baseline) is scored on, seed :data:`FINAL_SEED`
    :param eval_freq: timesteps between the 200-fire evaluations that pick the best model
    """

    experiment: str
    config: str
    seed: int
    algo: str = "dqn"
    preset: str = "tuned"
    env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    timesteps: int = 300_000
    n_envs: int = 8
    final_episodes: int = 500
    eval_freq: int = 25_000

    @property
    def name(self) -> str:
        return f"{self.config}_seed{self.seed}"


def jobs_for(
    experiment: str, seeds: Iterable[int] = range(5), timesteps: int = 300_000, final_episodes: int = 500
) -> list[Job]:
    """The jobs of ``experiment`` (``ablation``, ``drones`` or ``algorithms``), seed by seed: every
    configuration's job at the first seed, then at the second, and so on.

    ``drones`` runs ``round(DRONE_SLOTS / n_drones)`` forests per job (40 forests for 1 drone, 8 for 5,
    5 for 8: 39 to 42 drone slots per vector step), so every team size has the same budget of timesteps
    (drone-steps) and, as the tuned preset trains 4 gradient steps per vector step, the same gradient steps
    per timestep within 5%; it ends with the local greedy and full-map oracle baselines at every team size.
    ``algorithms`` ends with the four baselines (``algo="baseline"``)."""
    common: dict[str, Any] = {"experiment": experiment, "timesteps": timesteps, "final_episodes": final_episodes}
    configs: list[dict[str, Any]] = []  # the keyword arguments of Job but the seed
    if experiment == "ablation":
        for help_feature in (True, False):
            for log_temperature in (True, False):
                config = f"help{'On' if help_feature else 'Off'}_log{'On' if log_temperature else 'Off'}"
                env: dict[str, Any] = {"help_feature": help_feature, "log_temperature": log_temperature}
                configs.append({"config": config, "env_kwargs": env})
    elif experiment == "drones":
        for n_drones in range(1, 9):
            # about DRONE_SLOTS drone slots per vector step whatever the team size, so that every job sees
            # the same gradient steps per timestep within 5% (the tuned preset trains 4 per vector step)
            n_envs = max(1, round(DRONE_SLOTS / n_drones))
            for help_feature in (True, False):
                config = f"drones{n_drones}_help{'On' if help_feature else 'Off'}"
                env = {"n_drones": n_drones, "help_feature": help_feature}
                configs.append({"config": config, "env_kwargs": env, "n_envs": n_envs})
        for name in ("greedy", "oracle"):  # the heuristics at every team size, scored on the same seed's fires
            configs += [
                {"config": f"drones{n}_{name}", "algo": "baseline", "preset": name, "env_kwargs": {"n_drones": n}}
                for n in range(1, 9)
            ]
    elif experiment == "algorithms":
        variants = [
            ("dqn_tuned", "dqn", "tuned"),
            ("dqn_paper", "dqn", "paper"),
            ("qrdqn_tuned", "qrdqn", "tuned"),
            ("ppo", "ppo", "paper"),
            ("a2c", "a2c", "paper"),
        ]
        configs = [{"config": config, "algo": algo, "preset": preset} for config, algo, preset in variants]
        from sb3_wildfire.baselines import BASELINES  # the baselines, scored on the same fires

        configs += [{"config": f"baseline_{name}", "algo": "baseline", "preset": name} for name in BASELINES]
    else:
        raise ValueError(f"`experiment` must be one of ['ablation', 'drones', 'algorithms'] for jobs, got {experiment!r}")
    # seed-major: a sweep stopped early has every configuration at its first seeds
    return [Job(seed=seed, **config, **common) for seed in seeds for config in configs]


def _claim(lock: Path) -> bool:
    """Take ``lock`` for this process (an exclusive create); a lock left by a dead process on this host is
    taken over. ``False`` when another live worker holds it."""
    me = f"{socket.gethostname()}:{os.getpid()}"
    for _ in range(2):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            host, _, pid = lock.read_text().partition(":")
            if host != socket.gethostname() or not pid.isdigit() or _alive(int(pid)):
                return False
            lock.unlink(missing_ok=True)  # stale: its process is gone
            continue
        with os.fdopen(fd, "w") as handle:
            handle.write(me)
        return True
    return False


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def run_job(job: Job, output: str | os.PathLike, threads: int = 1) -> dict[str, Any] | None:
    """Train and score one job (a baseline job: only score); returns (and writes) its result.

    A job whose result exists is not run again (its result is returned), unless that result was written for
    different settings under the same name, which raises ``ValueError``; a job another live worker holds
    (``<job>.lock``) is skipped (``None``). Each attempt trains in a new run folder under ``runs/<job>/``,
    so nothing already written is deleted.
    """
    import torch

    from sb3_wildfire.evaluation import evaluate
    from sb3_wildfire.train import load_model, train

    folder = Path(output) / job.experiment
    result_file = folder / f"{job.name}.json"
    if result_file.exists():
        result = json.loads(result_file.read_text())
        _check_same_job(job, result.get("job", {}), result_file)
        return result
    folder.mkdir(parents=True, exist_ok=True)
    lock = folder / f"{job.name}.lock"
    if not _claim(lock):
        return None
    try:
        torch.set_num_threads(threads)
        started = time.perf_counter()
        if job.algo == "baseline":
            return _write_result(job, result_file, _run_baseline(job), started, model=None)
        _, run_dir = train(
            job.algo,
            n_envs=job.n_envs,
            total_timesteps=job.timesteps,
            seed=job.seed,
            preset=job.preset,
            env_kwargs=job.env_kwargs,
            output=folder / "runs" / job.name,
            checkpoint_freq=0,
            eval_freq=job.eval_freq,
            eval_episodes=200,
            verbose=0,
            threads=threads,
        )
        train_seconds = time.perf_counter() - started
        best = run_dir / "eval" / "best_model.zip"
        model_file = best if best.exists() else run_dir / "final_model.zip"
        final = evaluate(load_model(model_file), job.final_episodes, seed=FINAL_SEED, **job.env_kwargs)
        return _write_result(job, result_file, final, started, model_file.relative_to(folder), train_seconds)
    finally:
        lock.unlink(missing_ok=True)


def _check_same_job(job: Job, recorded: dict[str, Any], result_file: Path) -> None:
    expected = json.loads(json.dumps(dataclasses.asdict(job)))  # as JSON would give it back
    differ = [
        f"{key}: {recorded.get(key)!r} there, {value!r} here" for key, value in expected.items() if recorded.get(key) != value
    ]
    if differ:
        raise ValueError(
            f"{str(result_file)!r} holds the result of another job of the same name ({'; '.join(differ)}): "
            "move it away or give another output folder"
        )


def _run_baseline(job: Job) -> EvaluationResult:
    from sb3_wildfire.baselines import evaluate_baseline

    return evaluate_baseline(job.preset, job.final_episodes, seed=FINAL_SEED, policy_seed=job.seed, **job.env_kwargs)


def _write_result(
    job: Job, result_file: Path, final: EvaluationResult, started: float, model: Path | None, train_seconds: float = 0.0
) -> dict[str, Any]:
    """Write ``result_file`` atomically (a temporary file, then a rename) and return its content."""
    result = {
        "job": dataclasses.asdict(job),
        **final.summary(),
        "train_seconds": round(train_seconds, 1),
        "total_seconds": round(time.perf_counter() - started, 1),
        "model": None if model is None else str(model),
    }
    tmp = result_file.with_name(f".{result_file.name}.tmp")
    tmp.write_text(json.dumps(result, indent=2) + "\n")
    os.replace(tmp, result_file)
    return result


def _run_job_args(args: tuple[Job, str, int]) -> dict[str, Any] | None:
    return run_job(*args)


def run_jobs(jobs: list[Job], output: str | os.PathLike, workers: int = 1, threads: int = 1) -> list[dict[str, Any]]:
    """Run ``jobs`` in ``workers`` parallel processes (``spawn``ed, one torch thread each by default); returns
    the results of the jobs finished (now or before), leaving out those another worker holds."""
    if workers <= 1:
        results = [run_job(job, output, threads) for job in jobs]
    else:
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            results = list(pool.map(_run_job_args, [(job, str(output), threads) for job in jobs]))
    return [result for result in results if result is not None]


def run_jobs_on_storage(
    jobs: list[Job], output: str | os.PathLike, storage_url: str, study_name: str, threads: int = 1
) -> None:
    """Take jobs from a grid study on ``storage_url`` until every job has been started by some worker."""
    import optuna

    from sb3_wildfire.tune import make_storage

    storage = make_storage(storage_url)
    if storage is None:
        raise ValueError("a storage URL is needed to spread jobs over machines")
    by_name = {job.name: job for job in jobs}  # a grid over names, so that the job list's order may change
    sampler = optuna.samplers.GridSampler({"job": list(by_name)})
    try:
        study = optuna.create_study(
            study_name=study_name, storage=storage, sampler=sampler, direction="maximize", load_if_exists=True
        )
    except optuna.exceptions.DuplicatedStudyError:
        study = optuna.load_study(study_name=study_name, storage=storage, sampler=sampler)

    def objective(trial: optuna.Trial) -> float:
        job = by_name[str(trial.suggest_categorical("job", list(by_name)))]
        result = run_job(job, output, threads)
        if result is None:  # another worker runs this job right now
            raise optuna.TrialPruned(f"{job.name} is being run by another worker")
        return float(result["score_mean"])

    study.optimize(objective, n_trials=len(jobs))


def load_results(experiment: str, output: str | os.PathLike) -> list[dict[str, Any]]:
    """Every finished job's result of ``experiment`` under ``output``."""
    folder = Path(output) / experiment
    return [json.loads(file.read_text()) for file in sorted(folder.glob("*.json"))]


def summarize(experiment: str, output: str | os.PathLike) -> str:
    """A Markdown table: per configuration (in the sweep's order), the mean over seeds of each model's final
    score (over its ``final_episodes`` fires), its 95% CI over seeds (Student t; none with one seed), the
    seeds done, and (ablation) the paper's number. A baseline's interval is over its policy's seeds (the
    ``none`` baseline draws no random numbers, so its interval is 0)."""
    results = load_results(experiment, output)
    order = {job.config: index for index, job in enumerate(jobs_for(experiment, seeds=[0]))}
    by_config: dict[str, list[dict[str, Any]]] = {}
    for result in sorted(results, key=lambda r: (order.get(r["job"]["config"], len(order)), r["job"]["seed"])):
        by_config.setdefault(result["job"]["config"], []).append(result)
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


def _pyplot() -> Any:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as error:
        raise ImportError(
            "plotting needs matplotlib: install the `experiments` extra, pip install 'sb3-wildfire[experiments]'"
        ) from error
    return plt


def plot_drones(output: str | os.PathLike, path: str | os.PathLike) -> Path:
    """Fig. 5b from the finished ``drones`` jobs under ``output``: each model's final score (mean over its
    ``final_episodes`` fires) averaged over seeds against the number of drones, help feature on and off,
    with 95% CIs over seeds (Student t; none for a point with one seed), written as PNG to ``path``
    (through a temporary file, so a reader never sees half a figure). Needs matplotlib (the
    ``experiments`` extra)."""
    results = load_results("drones", output)
    if not results:
        raise FileNotFoundError(f"no finished drones job under {str(Path(output) / 'drones')!r}")
    plt = _pyplot()
    figure, axes = plt.subplots(figsize=(6.5, 4))
    seeds_per_point = []
    lines: list[tuple[str, dict[str, Any], dict[str, Any], float]] = [
        ("help feature on", {"algo": "dqn", "help_feature": True}, {"marker": "o"}, -0.06),
        ("help feature off", {"algo": "dqn", "help_feature": False}, {"marker": "s"}, 0.06),
        ("local greedy baseline", {"algo": "baseline", "preset": "greedy"}, {"linestyle": ":", "color": "gray"}, 0.0),
        ("full-map oracle", {"algo": "baseline", "preset": "oracle"}, {"linestyle": "--", "color": "black"}, 0.0),
    ]
    for label, match, style, offset in lines:  # offsets keep the two models' error bars apart
        points = []
        for n_drones in range(1, 9):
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
    axes.set_xlabel("drones")
    axes.set_ylabel(f"score ({'/'.join(map(str, episodes))} fires per model)")
    axes.set_title(f"Score against team size: mean and 95% CI over {seeds} seeds per point")
    axes.set_xticks(range(1, 9))
    axes.legend()
    axes.grid(alpha=0.3)
    figure.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    figure.savefig(tmp, dpi=120)
    plt.close(figure)
    os.replace(tmp, path)
    return path


def _matches(job: dict[str, Any], n_drones: int, match: dict[str, Any]) -> bool:
    env = job["env_kwargs"]
    if env.get("n_drones") != n_drones or job.get("algo", "dqn") != match["algo"]:
        return False
    if match["algo"] == "baseline":
        return bool(job["preset"] == match["preset"])
    return bool(env.get("help_feature", True) == match["help_feature"])


def plot_curves(run_dir: str | os.PathLike, output: str | os.PathLike) -> list[Path]:
    """Fig. 3 from a training run's event files: total reward (team return) and each reward component with
    moving averages over 100 and 500 fires, and score x 10, over the first 1,000 and the first 10,000 fires
    (``curves_1000.png``, ``curves_10000.png``; a shorter run draws all of its fires and says how many).
    Needs matplotlib (the ``experiments`` extra)."""
    plt = _pyplot()
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    events = sorted(Path(run_dir).rglob("events.out.tfevents.*"))
    if not events:
        raise FileNotFoundError(f"no TensorBoard event file under {str(run_dir)!r}")
    series: dict[str, list[tuple[int, float]]] = {}
    for file in events:
        accumulator = EventAccumulator(str(file), size_guidance={"scalars": 0})
        accumulator.Reload()
        for tag in accumulator.Tags()["scalars"]:
            if tag.startswith("wildfire/"):
                series.setdefault(tag, []).extend((e.step, e.value) for e in accumulator.Scalars(tag))
    if "wildfire/score" not in series:
        raise ValueError(f"{str(run_dir)!r} has no wildfire/* points: train with WildfireMetricsCallback")
    # one value per fire: a resumed run may have logged a fire index twice, keep the later point
    values = {tag: np.array([value for _, value in sorted(dict(points).items())]) for tag, points in series.items()}
    output = Path(output)
    output.mkdir(parents=True, exist_ok=True)
    curves = [
        ("wildfire/team_return", "total reward", 1.0),
        ("wildfire/reward_clean", "clean", 1.0),
        ("wildfire/reward_temperature", "temperature", 1.0),
        ("wildfire/reward_help", "help", 1.0),
        ("wildfire/score", "score x 10", 10.0),
    ]
    written = []
    for limit, window, name in ((1000, 100, "curves_1000.png"), (10_000, 500, "curves_10000.png")):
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
        figure.savefig(output / name, dpi=120)
        plt.close(figure)
        written.append(output / name)
    return written
