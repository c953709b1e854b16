"""The paper's experiments as sweeps of independent jobs: what each sweep trains and scores.

Experiments: ``ablation`` (Table I: help feature x log temperature), ``drones`` (Fig. 5b: 1 to 8 drones,
help on and off, with the local greedy, full-map oracle and coordinated heuristics at every team size), ``algorithms`` (MADQN
against PPO, A2C and QR-DQN at an equal budget, and the four baselines) and ``weather`` (the tuned MADQN
under each weather scenario beyond the paper, beside the four baselines under the same weather) and
``guidance`` (heuristic-guided MADQN, :mod:`sb3_wildfire.guidance`: no guidance, guided exploration,
demonstrations, both, and both with DQfD's margin loss, for the tuned and the paper's presets).
:mod:`.runner` runs the jobs, :mod:`.results` tabulates them and :mod:`.figures` draws Fig. 5b and the
guidance and algorithms learning curves (:mod:`.curves` Fig. 3, from one run).
"""

from __future__ import annotations

import dataclasses
import hashlib
import inspect
import json
from collections.abc import Iterable
from typing import Any

from sb3_wildfire.algos import PRESETS, algo_names
from sb3_wildfire.common.validation import MAX_SEED, check_choice, check_int, check_seed
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.scenarios import HARDEST_SCENARIO, SCENARIOS
from sb3_wildfire.evaluation.baselines import baseline_names
from sb3_wildfire.guidance.config import GUIDE_KWARGS, check_guidance
from sb3_wildfire.runs import json_ready
from sb3_wildfire.runs.train import train

#: ``train``'s parameters: a job trains with the same forests and evaluations as ``sb3-wildfire train``.
_TRAIN = inspect.signature(train).parameters

__all__ = [
    "DRONE_SLOTS",
    "EXPERIMENTS",
    "FINAL_SEED",
    "GUIDANCE_SCENARIO_VARIANTS",
    "GUIDANCE_TARGET",
    "GUIDANCE_VARIANTS",
    "MAX_SEEDS",
    "PAPER_TABLE_I",
    "WEATHER_SCENARIOS",
    "Job",
    "jobs_for",
]

EXPERIMENTS = ("ablation", "drones", "algorithms", "weather", "guidance")
#: Most seeds per configuration ``sb3-wildfire experiment --seeds`` takes (the paper's sweeps use 5).
MAX_SEEDS = 1_000
#: The scenarios of the ``weather`` sweep (the calm "paper" one is Table I's ``helpOn_logOn``).
WEATHER_SCENARIOS = ("windy", "humid", "dry-windy-hills", "spetses")

#: The paper's Table I, keyed by (help_feature, log_temperature).
PAPER_TABLE_I = {(True, True): 0.90, (True, False): 0.77, (False, True): 0.88, (False, False): 0.65}
#: Drone slots per vector step in the ``drones`` sweep (8 forests x 5 drones, as in the other sweeps).
DRONE_SLOTS = 40
#: Seed of the fires each job's final model is scored on (selection used the evaluation seed).
FINAL_SEED = 2_000_003
#: The ``guidance`` sweep's variants: ``train``'s guidance keywords of each (the full-map oracle guides:
#: the strongest heuristic, 0.932 over 500 fires; half of the exploratory actions; 50 demonstration fires,
#: about 5% of the fires the tuned preset needs to reach 0.90).
GUIDANCE_VARIANTS: dict[str, dict[str, Any]] = {
    "none": {},
    "exploration": {"guide": "oracle", "guide_fraction": 0.5},
    "demonstrations": {"guide": "oracle", "guide_fraction": 0.0, "demo_fires": 50},
    "both": {"guide": "oracle", "guide_fraction": 0.5, "demo_fires": 50},
    "margin": {"guide": "oracle", "guide_fraction": 0.5, "demo_fires": 50, "margin_weight": 1.0},
    # DQfD's pre-training phase too: 3,000 gradient steps on the demonstrations alone before the first step
    "pretrained": {"guide": "oracle", "guide_fraction": 0.5, "demo_fires": 50, "margin_weight": 1.0, "pretrain_steps": 3000},
}
#: The variants the ``guidance`` sweep also trains under the hardest scenario (tuned preset).
GUIDANCE_SCENARIO_VARIANTS = ("none", "both", "pretrained")
#: The evaluation score whose first reach the ``guidance`` and ``algorithms`` sweeps time (fires, timesteps, seconds).
GUIDANCE_TARGET = 0.90
#: The weather the ``algorithms`` sweep compares the algorithms under besides calm air (the hardest scenario).
COMPARISON_SCENARIO = "spetses"


def compared_algos() -> tuple[str, ...]:
    """Return the algorithms the ``algorithms`` sweep compares: every plain algorithm of the registry.

    Each trains with its tuned preset (:func:`~sb3_wildfire.algos.presets.default_hyperparams`); MAPPO's is PPO's
    with a critic of the global state, so IPPO and MAPPO differ by their critic alone.
    """
    return algo_names()


@dataclasses.dataclass(frozen=True)
class Job:
    """One training run of a sweep and its final evaluation.

    :param experiment: the sweep (``ablation``, ``drones`` or ``algorithms``), the folder of its results
    :param config: the configuration's name; with ``seed``, the job's :attr:`name`
    :param seed: seed of the model and the training fires (of the policy, for a baseline)
    :param algo: one of :data:`sb3_wildfire.algos.ALGORITHMS`, or ``"baseline"``: no training, the heuristic
        ``policy`` scored on the final fires
    :param preset: the hyperparameter preset (``tuned`` or ``paper``) of a trained job
    :param policy: the heuristic of a baseline job (one of :data:`sb3_wildfire.evaluation.baselines.BASELINES`);
        ``None`` for a trained job
    :param env_kwargs: environment keywords (:class:`~sb3_wildfire.envs.config.WildfireConfig`)
    :param timesteps: training budget, one timestep per drone per step (unused by a baseline)
    :param n_envs: forests stepped together in training (unused by a baseline)
    :param final_episodes: fires the final model (or baseline) is scored on, seed :data:`FINAL_SEED`
    :param eval_freq: timesteps between the 200-fire evaluations that pick the best model
    :param guidance: ``train``'s heuristic-guidance keywords (:mod:`sb3_wildfire.guidance`; empty: none)
    """

    experiment: str
    config: str
    seed: int
    algo: str = "dqn"
    preset: str = "tuned"
    policy: str | None = None
    env_kwargs: dict[str, Any] = dataclasses.field(default_factory=dict)
    timesteps: int = 300_000
    n_envs: int = _TRAIN["n_envs"].default
    final_episodes: int = 500
    eval_freq: int = _TRAIN["eval_freq"].default
    guidance: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        unknown = sorted(set(self.guidance) - set(GUIDE_KWARGS))
        if unknown:
            raise ValueError(f"`guidance` has keys train() does not take: {unknown}; it takes {sorted(GUIDE_KWARGS)}")
        check_guidance(**self.guidance)
        if self.guidance and self.algo not in ("dqn", "qrdqn"):
            raise ValueError(f"a job with `guidance` trains 'dqn' or 'qrdqn', got algo={self.algo!r}")
        check_choice("algo", self.algo, (*algo_names(), "baseline"))
        check_choice("preset", self.preset, PRESETS)
        if self.policy is not None:
            check_choice("policy", self.policy, baseline_names())
        check_seed("seed", self.seed, optional=False)
        for name in ("timesteps", "n_envs", "final_episodes", "eval_freq"):
            check_int(name, getattr(self, name), 1)
        if (self.algo == "baseline") != (self.policy is not None):
            raise ValueError(
                f"a job has a `policy` exactly when `algo` is 'baseline', got algo={self.algo!r}, policy={self.policy!r}"
            )

    @property
    def name(self) -> str:
        """The job's name: its configuration and seed (the file name of its result)."""
        return f"{self.config}_seed{self.seed}"

    def record(self) -> dict[str, Any]:
        """Return the job as a result file records it (JSON types), with :meth:`hyperparams_digest`."""
        return {**dataclasses.asdict(self), "hyperparams_digest": self.hyperparams_digest()}

    def hyperparams_digest(self) -> str | None:
        """Return a digest of the keyword arguments the job trains with (``None`` for a baseline).

        A result records it, so a result of another version's preset (the same job record otherwise) is not
        taken for today's job: :func:`~sb3_wildfire.experiments.runner.run_job` refuses it, naming the field.
        """
        if self.algo == "baseline":
            return None
        from sb3_wildfire.algos.presets import default_hyperparams

        config = WildfireConfig(**self.env_kwargs)
        params = default_hyperparams(self.algo, self.preset, self.timesteps, config.grid_size, config)
        text = json.dumps(json_ready({**params, **self.guidance}), sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    @staticmethod
    def normalize_record(record: dict[str, Any]) -> dict[str, Any]:
        """Return a result file's job record in today's fields.

        Results of version 0.1 named a baseline's policy in ``preset``; they read as ``policy`` now. Results
        written before guidance existed read with no guidance.
        """
        record = dict(record)
        if record.get("algo") == "baseline" and "policy" not in record:
            record["policy"], record["preset"] = record.get("preset"), "tuned"
        record.setdefault("policy", None)
        record.setdefault("guidance", {})
        return record


_JOB_DEFAULTS: dict[str, Any] = {field.name: field.default for field in dataclasses.fields(Job)}


def jobs_for(
    experiment: str,
    seeds: Iterable[int] = range(5),
    timesteps: int = _JOB_DEFAULTS["timesteps"],
    final_episodes: int = _JOB_DEFAULTS["final_episodes"],
) -> list[Job]:
    """Return the jobs of ``experiment`` (one of :data:`EXPERIMENTS`), seed by seed.

    Every configuration's job at the first seed comes first, then at the second, and so on.

    ``drones`` runs ``round(DRONE_SLOTS / n_drones)`` forests per job (40 forests for 1 drone, 8 for 5,
    5 for 8: 39 to 42 drone slots per vector step), so every team size has the same budget of timesteps
    (drone-steps) and, as the tuned preset trains 4 gradient steps per vector step, the same gradient steps
    per timestep within 5%; it ends with the local greedy, full-map oracle and coordinated baselines at every
    team size.
    ``algorithms`` trains every algorithm of :func:`compared_algos` with its tuned preset (``ALGO_tuned``), then
    scores the baselines (``algo="baseline"``), in calm air and then under :data:`COMPARISON_SCENARIO`
    (``spetses-ALGO_tuned``, ``spetses-baseline_NAME``); its jobs also score their final model and record
    their evaluations, the first at :data:`GUIDANCE_TARGET` and their update counts. ``guidance`` trains each of
    :data:`GUIDANCE_VARIANTS` with the tuned preset (``VARIANT_tuned``), then with the paper's
    (``VARIANT_paper``), then :data:`GUIDANCE_SCENARIO_VARIANTS` under the hardest weather scenario
    (``spetses-VARIANT_tuned``): 15 configurations; its jobs also score their final model and time the
    first evaluation at :data:`GUIDANCE_TARGET`.
    """
    check_choice("experiment", experiment, EXPERIMENTS)
    check_int("timesteps", timesteps, 1)
    check_int("final_episodes", final_episodes, 1)
    seeds = [check_int("seeds", seed, 0, MAX_SEED) for seed in seeds]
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
        for name in ("greedy", "oracle", "coordinated"):  # the heuristics at every team size, on the same seed's fires
            configs += [
                {"config": f"drones{n}_{name}", "algo": "baseline", "policy": name, "env_kwargs": {"n_drones": n}}
                for n in range(1, 9)
            ]
    elif experiment == "weather":
        for scenario in WEATHER_SCENARIOS:  # the tuned MADQN, then the baselines under the same weather
            env = dict(SCENARIOS[scenario])
            configs.append({"config": f"{scenario}_dqn", "env_kwargs": env})
            configs += [
                {"config": f"{scenario}_{name}", "algo": "baseline", "policy": name, "env_kwargs": env}
                for name in baseline_names()
            ]
    elif experiment == "guidance":
        configs = [
            {"config": f"{variant}_{preset}", "preset": preset, "guidance": dict(guidance)}
            for preset in PRESETS
            for variant, guidance in GUIDANCE_VARIANTS.items()
        ]
        configs += [  # and under the hardest weather, with the tuned preset
            {
                "config": f"{HARDEST_SCENARIO}-{variant}_tuned",
                "guidance": dict(GUIDANCE_VARIANTS[variant]),
                "env_kwargs": dict(SCENARIOS[HARDEST_SCENARIO]),
            }
            for variant in GUIDANCE_SCENARIO_VARIANTS
        ]
    else:  # algorithms: every algorithm with its tuned preset, in calm air and under the comparison's weather
        for weather in (None, COMPARISON_SCENARIO):
            env = dict(SCENARIOS[weather]) if weather else {}
            prefix = f"{weather}-" if weather else ""
            configs += [
                {"config": f"{prefix}{algo}_tuned", "algo": algo, "env_kwargs": dict(env)} for algo in compared_algos()
            ]
            configs += [
                {"config": f"{prefix}baseline_{name}", "algo": "baseline", "policy": name, "env_kwargs": dict(env)}
                for name in baseline_names()
            ]
    # seed-major: a sweep stopped early has every configuration at its first seeds
    return [Job(seed=seed, **config, **common) for seed in seeds for config in configs]
