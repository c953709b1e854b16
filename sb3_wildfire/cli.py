"""The ``sb3-wildfire`` command: train, evaluate, render and bench."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path
from typing import Any

from sb3_wildfire.config import WildfireConfig

__all__ = ["main"]

_ENV_FIELDS = list(dataclasses.fields(WildfireConfig))
#: Defaults of ``sb3-wildfire train`` for a new run (with ``--resume`` the run's own values hold).
_TRAIN = {
    "algo": "dqn",
    "preset": "tuned",
    "n_envs": 8,
    "seed": 0,
    "checkpoint_freq": 100_000,
    "eval_freq": 25_000,
    "eval_episodes": 200,
}
#: Timesteps of ``sb3-wildfire train`` when ``--timesteps`` is not given.
DEFAULT_TIMESTEPS = 400_000
#: Flags that describe a new run, so they cannot go with ``--resume``.
_NEW_RUN_ONLY = (*_TRAIN, "run_name", "stop_score", "hyperparams")


# ------------------------------------------------------------------ argument types
def _int_at_least(low: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"must be >= {low}, got {value}")
        return value

    parse.__name__ = f"int >= {low}"
    return parse


def _int(text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer, got {text!r}") from None


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None


def _positive_float(text: str) -> float:
    value = _float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def _hyperparams(text: str) -> dict[str, Any]:
    source = Path(text).read_text() if not text.lstrip().startswith("{") and Path(text).is_file() else text
    try:
        value = json.loads(source)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"must be a JSON object or a JSON file, got {text!r} ({error})") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"must be a JSON object, got {text!r}")
    return value


def _add_env_arguments(parser: argparse.ArgumentParser, defaults: bool = True) -> None:
    group = parser.add_argument_group("environment", "keyword arguments of the wildfire env")
    for field in _ENV_FIELDS:
        flag = "--" + field.name.replace("_", "-")
        if field.type in ("bool", bool):
            shown = " (default: on)" if defaults else ""
            group.add_argument(
                flag,
                dest=field.name,
                action=argparse.BooleanOptionalAction,
                default=argparse.SUPPRESS,
                help=f"`{field.name}`{shown}",
            )
            continue
        kind = _int if field.type in ("int", int) else _float
        shown = f" (default: {field.default})" if defaults else ""
        group.add_argument(flag, dest=field.name, type=kind, default=argparse.SUPPRESS, help=f"`{field.name}`{shown}")


def _env_kwargs(parser: argparse.ArgumentParser, args: argparse.Namespace) -> dict[str, Any]:
    kwargs = {field.name: getattr(args, field.name) for field in _ENV_FIELDS if hasattr(args, field.name)}
    try:
        WildfireConfig(**kwargs)
    except (TypeError, ValueError) as error:
        parser.error(str(error))
    return kwargs


def _parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    from sb3_wildfire.baselines import BASELINES
    from sb3_wildfire.evaluation import EVAL_SEED
    from sb3_wildfire.experiments import EXPERIMENTS
    from sb3_wildfire.train import ALGORITHMS, PRESETS

    parser = argparse.ArgumentParser(
        prog="sb3-wildfire", description="Multi-drone wildfire suppression with Stable-Baselines3."
    )
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    train = commands.add_parser("train", help="train a policy shared by all drones (default: our tuned MADQN)")
    train.add_argument("--algo", choices=ALGORITHMS, default=None, help=f"algorithm (default: {_TRAIN['algo']})")
    train.add_argument(
        "--preset",
        choices=PRESETS,
        default=None,
        help="hyperparameters: tuned (ours, for DQN and QR-DQN) or paper (the paper's) (default: tuned)",
    )
    train.add_argument(
        "--n-envs", type=_int_at_least(1), default=None, help=f"forests stepped together (default: {_TRAIN['n_envs']})"
    )
    train.add_argument(
        "--timesteps",
        type=_int_at_least(1),
        default=None,
        help=f"total timesteps, one per drone per step (default: {DEFAULT_TIMESTEPS}; with --resume: the run's own)",
    )
    train.add_argument(
        "--seed", type=_int_at_least(0), default=None, help="seed of the model and the training fires (default: 0)"
    )
    train.add_argument("--output", default="runs", help="folder that receives the new run folder (default: ./runs)")
    train.add_argument("--run-name", default=None, help="name of the run folder (default: ALGO_N, the first free N)")
    train.add_argument(
        "--checkpoint-freq",
        type=_int_at_least(0),
        default=None,
        help=f"timesteps between checkpoints, 0 for none (default: {_TRAIN['checkpoint_freq']})",
    )
    train.add_argument(
        "--eval-freq",
        type=_int_at_least(0),
        default=None,
        help=f"timesteps between evaluations, 0 for none (default: {_TRAIN['eval_freq']})",
    )
    train.add_argument(
        "--eval-episodes",
        type=_int_at_least(1),
        default=None,
        help=f"fires per evaluation (default: {_TRAIN['eval_episodes']})",
    )
    train.add_argument("--stop-score", type=_float, default=None, help="stop once an evaluation reaches this mean score")
    train.add_argument(
        "--hyperparams",
        type=_hyperparams,
        default=None,
        help="JSON object (or file) updating the preset's keyword arguments",
    )
    train.add_argument("--resume", metavar="RUN", default=None, help="continue the run folder RUN from its last checkpoint")
    train.add_argument("--threads", type=_int_at_least(1), default=1, help="torch threads (default: 1)")
    train.add_argument(
        "--progress-bar",
        action=argparse.BooleanOptionalAction,
        default=sys.stderr.isatty(),
        help="show a progress bar (default: on a terminal)",
    )
    train.add_argument("--quiet", action="store_true", help="print only the run folder")
    _add_env_arguments(train)

    evaluate = commands.add_parser("evaluate", help="mean score of a model over K fires, with a 95%% confidence interval")
    evaluate.add_argument("model", nargs="?", help="a model .zip (a run folder's final_model.zip, best model or checkpoint)")
    evaluate.add_argument("--pretrained", action="store_true", help="the MADQN shipped with the package, instead of MODEL")
    evaluate.add_argument("--episodes", type=_int_at_least(1), default=200, help="number of fires (default: 200)")
    evaluate.add_argument("--seed", type=_int_at_least(0), default=EVAL_SEED, help=f"seed of the fires (default: {EVAL_SEED})")
    evaluate.add_argument("--stochastic", action="store_true", help="sample actions instead of acting greedily")
    evaluate.add_argument("--json", action="store_true", help="print the figures as JSON")
    evaluate.add_argument("--threads", type=_int_at_least(1), default=1, help="torch threads (default: 1)")
    _add_env_arguments(evaluate, defaults=False)

    render = commands.add_parser("render", help="one fire played by a model, as a GIF")
    render.add_argument("model", nargs="?", help="a model .zip")
    render.add_argument("--pretrained", action="store_true", help="the MADQN shipped with the package, instead of MODEL")
    render.add_argument("--output", required=True, help="the GIF to write (must not exist)")
    render.add_argument("--seed", type=_int_at_least(0), default=0, help="seed of the fire (default: 0)")
    render.add_argument("--fps", type=_positive_float, default=10.0, help="frames per second (default: 10)")
    _add_env_arguments(render, defaults=False)

    baseline = commands.add_parser("baseline", help="mean score of a heuristic baseline over K fires")
    baseline.add_argument("--policy", choices=BASELINES, required=True, help="the baseline")
    baseline.add_argument("--episodes", type=_int_at_least(1), default=200, help="number of fires (default: 200)")
    baseline.add_argument("--seed", type=_int_at_least(0), default=EVAL_SEED, help=f"seed of the fires (default: {EVAL_SEED})")
    baseline.add_argument("--json", action="store_true", help="print the figures as JSON")
    _add_env_arguments(baseline)

    experiment = commands.add_parser(
        "experiment", help="the paper's experiments as resumable sweeps (ablation, drones, algorithms, curves)"
    )
    experiment.add_argument("name", choices=EXPERIMENTS, help="the experiment")
    experiment.add_argument("--output", default="runs/experiments", help="folder of the results (default: runs/experiments)")
    experiment.add_argument("--seeds", type=_int_at_least(1), default=5, help="seeds per configuration (default: 5)")
    experiment.add_argument("--timesteps", type=_int_at_least(1), default=300_000, help="timesteps per run (default: 300000)")
    experiment.add_argument(
        "--final-episodes", type=_int_at_least(1), default=500, help="fires scoring each model (default: 500)"
    )
    experiment.add_argument("--workers", type=_int_at_least(1), default=1, help="parallel processes (default: 1)")
    experiment.add_argument("--storage", default=None, help="spread the jobs over machines through this Optuna storage")
    experiment.add_argument("--study-name", default=None, help="with --storage: the grid study (default: the experiment name)")
    experiment.add_argument(
        "--summary-only",
        action="store_true",
        help="print the table of the finished jobs and exit (drones also writes OUTPUT/drones.png, with or without it)",
    )
    experiment.add_argument("--run", default=None, help="curves: the training run folder to plot")

    tune = commands.add_parser("tune", help="the paper's random hyperparameter search (Optuna), shared by many workers")
    tune.add_argument(
        "--storage",
        default=None,
        help="journal:PATH, a .log file, or an RDB URL such as postgresql://... (default: in memory)",
    )
    tune.add_argument("--study-name", default="madqn", help="the study every worker joins (default: madqn)")
    tune.add_argument("--n-trials", type=_int_at_least(0), default=10, help="trials this worker runs (default: 10)")
    tune.add_argument(
        "--timesteps", type=_int_at_least(1), default=200_000, help="training timesteps per trial (default: 200000)"
    )
    tune.add_argument("--n-envs", type=_int_at_least(1), default=8, help="forests per trial (default: 8)")
    tune.add_argument(
        "--eval-episodes", type=_int_at_least(1), default=200, help="fires of each trial's evaluation (default: 200)"
    )
    tune.add_argument("--seed", type=_int_at_least(0), default=None, help="seed of this worker's sampler (default: fresh)")
    tune.add_argument("--threads", type=_int_at_least(1), default=1, help="torch threads (default: 1)")
    tune.add_argument("--create-only", action="store_true", help="create the study and exit (start workers after)")
    tune.add_argument("--show-best", action="store_true", help="print the best trial's hyperparameters as JSON and exit")
    _add_env_arguments(tune)

    bench = commands.add_parser("bench", help="throughput of the vector env and DQN (env), or time to a 0.90 MADQN (train)")
    bench.add_argument("what", nargs="?", choices=["env", "train"], default="env", help="what to measure (default: env)")
    bench.add_argument("--target", type=_float, default=0.90, help="train: the 200-fire score to reach (default: 0.90)")
    bench.add_argument("--seed", type=_int_at_least(0), default=0, help="train: the training seed (default: 0)")
    bench.add_argument("--preset", choices=PRESETS, default="tuned", help="train: the hyperparameters (default: tuned)")
    bench.add_argument("--seconds", type=_float, default=3.0, help="time per vector-env figure (default: 3)")
    bench.add_argument(
        "--dqn-timesteps", type=_int_at_least(1000), default=50_000, help="timesteps of the DQN measurement (default: 50000)"
    )
    subparsers = {
        "train": train,
        "evaluate": evaluate,
        "render": render,
        "baseline": baseline,
        "experiment": experiment,
        "tune": tune,
        "bench": bench,
    }
    return parser, subparsers


# ------------------------------------------------------------------------ commands
def _run_config_for(model_path: Path) -> dict[str, Any]:
    """The ``config.json`` of the run a model file belongs to, if any."""
    for folder in (model_path.parent, model_path.parent.parent):
        config = folder / "config.json"
        if config.is_file():
            try:
                return json.loads(config.read_text())
            except json.JSONDecodeError:
                return {}
    return {}


def _model_argument(parser: argparse.ArgumentParser, args: argparse.Namespace) -> str:
    """MODEL or --pretrained, exactly one of them."""
    if args.pretrained == (args.model is not None):
        parser.error("give either MODEL or --pretrained")
    if args.pretrained:
        from sb3_wildfire.pretrained import pretrained_model_path

        return str(pretrained_model_path())
    return args.model


def _load(parser: argparse.ArgumentParser, path: str):
    from sb3_wildfire.train import ModelFileError, load_model

    try:
        return load_model(path)
    except ModelFileError as error:
        parser.exit(2, f"sb3-wildfire: error: {error}\n")


def _command_train(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from sb3_wildfire.train import TrainingInterrupted, resume, train

    verbose = 0 if args.quiet else 1
    given = [name for name in _NEW_RUN_ONLY if getattr(args, name) is not None]
    given += [field.name for field in _ENV_FIELDS if hasattr(args, field.name)]
    if args.resume is None:
        for name, value in _TRAIN.items():
            if getattr(args, name) is None:
                setattr(args, name, value)
    try:
        if args.resume is not None:
            if given:
                flags = ", ".join("--" + name.replace("_", "-") for name in given)
                parser.error(f"argument --resume: continues the run with its own settings; drop {flags}")
            if not Path(args.resume, "config.json").is_file():
                parser.error(f"argument --resume: {args.resume!r} is not a run folder (no config.json)")
            _, run_dir = resume(
                args.resume,
                total_timesteps=args.timesteps,
                progress_bar=args.progress_bar,
                threads=args.threads,
                verbose=verbose,
            )
        else:
            env_kwargs = _env_kwargs(parser, args)
            _, run_dir = train(
                args.algo,
                n_envs=args.n_envs,
                total_timesteps=args.timesteps if args.timesteps is not None else DEFAULT_TIMESTEPS,
                seed=args.seed,
                preset=args.preset,
                env_kwargs=env_kwargs,
                hyperparams=args.hyperparams,
                output=args.output,
                run_name=args.run_name,
                checkpoint_freq=args.checkpoint_freq,
                eval_freq=args.eval_freq,
                eval_episodes=args.eval_episodes,
                stop_score=args.stop_score,
                progress_bar=args.progress_bar,
                threads=args.threads,
                verbose=verbose,
            )
    except TrainingInterrupted as stop:
        print(
            f"sb3-wildfire: {stop}; continue with: sb3-wildfire train --resume {stop.checkpoint.parent.parent}",
            file=sys.stderr,
        )
        return 128 + stop.signum
    except FileExistsError as error:
        parser.exit(2, f"sb3-wildfire: error: {error}\n")
    except FileNotFoundError as error:
        parser.exit(2, f"sb3-wildfire: error: {error}\n")
    print(run_dir)
    return 0


def _command_evaluate(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    import torch

    from sb3_wildfire.evaluation import evaluate

    torch.set_num_threads(args.threads)
    path = _model_argument(parser, args)
    model = _load(parser, path)
    env_kwargs = {**_run_config_for(Path(path)).get("env_kwargs", {}), **_env_kwargs(parser, args)}
    result = evaluate(model, args.episodes, seed=args.seed, deterministic=not args.stochastic, **env_kwargs)
    summary = {"model": path, "seed": args.seed, "env_kwargs": env_kwargs, **result.summary()}
    _print_result(path, args.seed, summary, args.json)
    return 0


def _command_render(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from sb3_wildfire.episodes import record_episode
    from sb3_wildfire.render import save_gif

    output = Path(args.output)
    if output.exists():
        parser.error(f"argument --output: {str(output)!r} already exists; it is not overwritten")
    if not output.parent.exists():
        parser.error(f"argument --output: folder {str(output.parent)!r} does not exist")
    path = _model_argument(parser, args)
    model = _load(parser, path)
    env_kwargs = {**_run_config_for(Path(path)).get("env_kwargs", {}), **_env_kwargs(parser, args)}
    frames, info = record_episode(model, seed=args.seed, **env_kwargs)
    save_gif(frames, str(output), fps=args.fps)
    print(f"{output}: {len(frames)} frames, score {info['score']:.3f}")
    return 0


def _print_result(label: str, seed: int, summary: dict[str, Any], as_json: bool) -> None:
    if as_json:
        print(json.dumps(summary, indent=2))
        return
    print(f"{label}: {summary['episodes']} fires (seed {seed})")
    print(f"  score          {summary['score_mean']:.4f} +/- {summary['score_ci95']:.4f} (95% CI)")
    print(f"  episode length {summary['episode_length_mean']:.1f}")
    print(f"  team return    {summary['team_return_mean']:.3f}")
    print(
        f"  components     clean {summary['reward_clean_mean']:.3f}, "
        f"temperature {summary['reward_temperature_mean']:.3f}, help {summary['reward_help_mean']:.3f}"
    )


def _command_baseline(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from sb3_wildfire.baselines import evaluate_baseline

    env_kwargs = _env_kwargs(parser, args)
    result = evaluate_baseline(args.policy, args.episodes, seed=args.seed, **env_kwargs)
    summary = {"policy": args.policy, "seed": args.seed, "env_kwargs": env_kwargs, **result.summary()}
    _print_result(f"baseline {args.policy}", args.seed, summary, args.json)
    return 0


def _command_experiment(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from sb3_wildfire import experiments

    if args.name == "curves":
        if args.run is None:
            parser.error("argument --run: the curves experiment needs a training run folder")
        for path in experiments.plot_curves(args.run, args.output):
            print(path)
        return 0
    jobs = experiments.jobs_for(args.name, range(args.seeds), args.timesteps, args.final_episodes)
    if not args.summary_only:
        if args.storage is not None:
            try:
                experiments.run_jobs_on_storage(jobs, args.output, args.storage, args.study_name or args.name)
            except ValueError as error:
                parser.error(f"argument --storage: {error}")
        else:
            experiments.run_jobs(jobs, args.output, workers=args.workers)
    print(experiments.summarize(args.name, args.output))
    if args.name == "drones" and experiments.load_results("drones", args.output):
        try:
            print(experiments.plot_drones(args.output, Path(args.output) / "drones.png"))
        except ImportError as error:  # the table is the result; the figure needs an extra
            print(f"no figure: {error}", file=sys.stderr)
    return 0


def _command_tune(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from sb3_wildfire.tune import best_hyperparams, describe, make_storage, open_study, run_worker

    try:
        storage = make_storage(args.storage)
    except ValueError as error:
        parser.error(f"argument --storage: {error}")
    env_kwargs = _env_kwargs(parser, args)
    if args.show_best:
        study = open_study(storage, args.study_name)
        if not any(t.value is not None for t in study.trials):
            parser.exit(2, f"sb3-wildfire: error: study {args.study_name!r} has no finished trial yet\n")
        print(json.dumps(best_hyperparams(study)))
        return 0
    if args.create_only:
        study = open_study(storage, args.study_name)
        print(f"study {study.study_name!r} ready ({len(study.trials)} trials so far)")
        return 0
    study = run_worker(
        storage,
        args.study_name,
        args.n_trials,
        timesteps=args.timesteps,
        n_envs=args.n_envs,
        eval_episodes=args.eval_episodes,
        env_kwargs=env_kwargs,
        seed=args.seed,
        threads=args.threads,
    )
    print(describe(study))
    return 0


def _command_bench(parser: argparse.ArgumentParser, args: argparse.Namespace) -> int:
    from sb3_wildfire.bench import bench_dqn, bench_train, bench_vec_env

    if args.what == "train":
        figures = bench_train(target=args.target, seed=args.seed, preset=args.preset)
        print(json.dumps(figures, indent=2))
        return 0

    print("Vector env (grid 32, 5 drones, random actions, finished forests reset)")
    print(f"{'forests':>8} {'slots':>6} {'drone-steps/s':>14}")
    for n_forests in (1, 16, 64):
        figures = bench_vec_env(n_forests, seconds=args.seconds)
        print(f"{n_forests:>8} {n_forests * 5:>6} {figures['drone_steps_per_s']:>14,.0f}")
    for preset in ("paper", "tuned"):
        figures = bench_dqn(args.dqn_timesteps, preset=preset)
        print()
        print(f"DQN ({preset} preset), 8 forests (40 slots), {args.dqn_timesteps} timesteps, 1 torch thread")
        print(f"  slot-steps/s        {figures['timesteps_per_s']:,.0f}")
        print(f"  share in the env    {100 * figures['env_share']:.1f}%")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``sb3-wildfire``; returns the exit status."""
    parser, subparsers = _parser()
    args = parser.parse_args(argv)
    handlers = {
        "train": _command_train,
        "evaluate": _command_evaluate,
        "render": _command_render,
        "baseline": _command_baseline,
        "experiment": _command_experiment,
        "tune": _command_tune,
        "bench": _command_bench,
    }
    return handlers[args.command](subparsers[args.command], args)


if __name__ == "__main__":
    sys.exit(main())
