"""Policies scored on the same fires, and the mean paired difference of their scores with its 95% CI.

Two policies' means over 500 fires each have confidence intervals of about 0.002 to 0.01, so a difference of
0.005 is argued from overlapping intervals. Scored on the same fires, the difference is measured fire by fire:
most of a fire's score is its own (where it started, how dense its forest is), and the paired difference's
interval is several times narrower than either mean's.

:func:`evaluate_on_same_fires` plays every policy on the same fires: fire ``i`` is the first fire of forest ``i``
of a vector env seeded once, so its vegetation and ignition come from the seed alone whatever the policy does
(a later fire of a forest starts from the generator's state after the earlier ones, which the policy changed).
Fires come in chunks of at most :func:`~sb3_wildfire.evaluation.batch_forests` forests (all 500 at once on a
grid 32): chunk 0 is seeded by ``seed``, chunk ``c`` by the first word of ``SeedSequence([seed, c])``. The
fire's spread draws from the env's generator, so two policies' fires start alike and then burn by their own
numbers: the pairing removes the fires' starts from the difference, not the spread's luck.

Each policy observes what it needs (a model what its record says, a heuristic and a planner the paper's features,
whatever ``env_kwargs``' ``observation``): the observation draws no random numbers, so the fires are the same.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, TypeAlias

import numpy as np

from sb3_wildfire.common.validation import check_choice, check_seed
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.heuristics import make_heuristic
from sb3_wildfire.envs.scenarios import scenario_kwargs
from sb3_wildfire.evaluation.planner import LookaheadPlanner
from sb3_wildfire.evaluation.scoring import (
    EVAL_SEED,
    Predictor,
    batch_forests,
    check_episodes,
    evaluate,
    mean_ci,
    with_model_observation,
)

if TYPE_CHECKING:
    from collections.abc import Callable

    from sb3_wildfire.envs.vec_env import WildfireVecEnv

__all__ = [
    "PAIRED_HEURISTICS",
    "PAIRED_POLICIES",
    "PairedComparison",
    "PolicySpec",
    "chunk_seed",
    "evaluate_on_same_fires",
    "paired_difference",
    "paired_policy",
]

#: What :func:`evaluate_on_same_fires` takes for a policy: a heuristic's name, a model (anything with SB3's
#: ``predict``), or a function building the policy for the env it will act on (a planner reading its simulator).
PolicySpec: TypeAlias = "str | Predictor | Callable[[WildfireVecEnv], Predictor]"


#: The policies ``sb3-wildfire evaluate --paired-with`` names: the heuristics, and the look-ahead planner on its defaults.
PAIRED_POLICIES = ("random", "greedy", "oracle", "coordinated", "planner")
#: The heuristics of :data:`PAIRED_POLICIES`: those a policy is paired with by name alone (no env to plan on).
PAIRED_HEURISTICS = tuple(name for name in PAIRED_POLICIES if name != "planner")


def paired_policy(name: str, seed: int | None = None) -> PolicySpec:
    """Return the :data:`PAIRED_POLICIES` entry ``name`` as :func:`evaluate_on_same_fires` takes it.

    A heuristic is its name; ``"planner"`` builds a :class:`~sb3_wildfire.evaluation.planner.LookaheadPlanner` on its
    defaults (common draws, horizon 5, 4 rollouts) seeded by ``seed`` for the env of each chunk.
    """
    check_choice("name", name, PAIRED_POLICIES)
    if name != "planner":
        return name

    def planner(env: WildfireVecEnv) -> Predictor:
        return LookaheadPlanner(env, seed=seed)

    return planner


def chunk_seed(seed: int, chunk: int) -> int:
    """Return the seed of chunk ``chunk`` of the fires of ``seed``: ``seed`` itself for chunk 0."""
    return seed if chunk == 0 else int(np.random.SeedSequence([seed, chunk]).generate_state(1)[0])


def paired_difference(scores: np.ndarray, reference: np.ndarray) -> tuple[float, float]:
    """Return the mean of ``scores - reference`` (fire by fire) and the half-width of its 95% Student-t interval."""
    scores, reference = np.asarray(scores, dtype=np.float64), np.asarray(reference, dtype=np.float64)
    if scores.shape != reference.shape or scores.ndim != 1:
        shapes = f"{scores.shape} and {reference.shape}"
        raise ValueError(f"paired scores must be two 1-D arrays of one length, got shapes {shapes}")
    return mean_ci(scores - reference)


@dataclasses.dataclass(repr=False)
class PairedComparison:
    """Scores of several policies on the same fires (row ``i`` of each array is fire ``i``).

    :param scores: each policy's score on each fire, by name
    :param lengths: each policy's steps of each fire, by name
    :param seed: the seed of the fires
    :param env_kwargs: the environment keywords the fires were played with
    """

    scores: dict[str, np.ndarray]
    lengths: dict[str, np.ndarray]
    seed: int
    env_kwargs: dict[str, Any]

    @property
    def n_episodes(self) -> int:
        return len(next(iter(self.scores.values())))

    def difference(self, name: str, reference: str) -> tuple[float, float]:
        """Return the mean paired difference of ``name``'s scores over ``reference``'s and its 95% CI half-width."""
        for label, value in (("name", name), ("reference", reference)):
            if value not in self.scores:
                raise KeyError(f"`{label}` must be one of the compared policies {sorted(self.scores)}, got {value!r}")
        return paired_difference(self.scores[name], self.scores[reference])

    def summary(self, reference: str | None = None) -> dict[str, dict[str, float | int]]:
        """Return each policy's mean score and CI, and its paired difference against ``reference``; ready for JSON.

        Against ``reference`` (the first policy when ``None``): the mean paired difference, its CI and the fires
        the policy scored higher, equal and lower on.
        """
        reference = next(iter(self.scores)) if reference is None else reference
        rows: dict[str, dict[str, float | int]] = {}
        for name, scores in self.scores.items():
            mean, half = mean_ci(scores)
            difference, difference_half = self.difference(name, reference)
            delta = scores - self.scores[reference]
            rows[name] = {
                "episodes": int(scores.size),
                "score_mean": mean,
                "score_ci95": half,
                "episode_length_mean": float(self.lengths[name].mean()),
                "reference": reference,  # type: ignore[dict-item]
                "difference_mean": difference,
                "difference_ci95": difference_half,
                "higher": int((delta > 0).sum()),
                "equal": int((delta == 0).sum()),
                "lower": int((delta < 0).sum()),
            }
        return rows

    def __repr__(self) -> str:
        rows = self.summary()
        cells = ", ".join(
            f"{name}={row['score_mean']:.4f} ({row['difference_mean']:+.4f} +/- {row['difference_ci95']:.4f})"
            for name, row in rows.items()
        )
        return f"PairedComparison(episodes={self.n_episodes}, {cells})"


def _build(spec: PolicySpec, env: WildfireVecEnv, policy_seed: int) -> Predictor:
    if isinstance(spec, str):
        return make_heuristic(spec, env=env, seed=policy_seed)
    if hasattr(spec, "predict"):
        return spec  # type: ignore[return-value]
    if callable(spec):
        return spec(env)
    raise TypeError(f"a policy must be a heuristic's name, a model or a function of the env, got {spec!r}")


def evaluate_on_same_fires(
    policies: Mapping[str, PolicySpec],
    n_episodes: int = 500,
    *,
    seed: int = EVAL_SEED,
    policy_seed: int | None = None,
    scenario: str | None = None,
    progress_bar: bool = False,
    **env_kwargs: Any,
) -> PairedComparison:
    """Score each of ``policies`` on the same ``n_episodes`` fires (see the module); greedy actions for models.

    :param policies: by name: a heuristic's name (``"coordinated"``), a model, or ``build(env)`` returning a
        policy for the :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv` it acts on (``lambda env:
        LookaheadPlanner(env, seed=0)``), built again for every chunk
    :param n_episodes: number of fires
    :param seed: seed of the fires
    :param policy_seed: seed of the heuristics' own generators (``seed`` when ``None``)
    :param scenario: start the env from one of :data:`~sb3_wildfire.envs.scenarios.SCENARIOS` (``env_kwargs``
        override its keywords)
    :param progress_bar: show a bar of each policy's fires
    :param env_kwargs: environment keywords (a model's observation is its own unless they name one)
    """
    from sb3_wildfire.envs.vec_env import WildfireVecEnv

    if not policies:
        raise ValueError("`policies` must name at least one policy, got none")
    n_episodes = check_episodes(n_episodes)
    seed = int(check_seed("seed", seed, optional=False) or 0)  # not optional: an int
    env_kwargs = scenario_kwargs(scenario, env_kwargs)
    grid_size = WildfireConfig(**env_kwargs).grid_size
    chunk = batch_forests(n_episodes, grid_size, max_parallel=n_episodes)
    scores: dict[str, np.ndarray] = {}
    lengths: dict[str, np.ndarray] = {}
    for name, spec in policies.items():
        if hasattr(spec, "predict"):
            kwargs = with_model_observation(spec, env_kwargs)
        else:  # a heuristic reads the paper's features (or the simulator), whatever the model observes
            kwargs = {key: value for key, value in env_kwargs.items() if key != "observation"}
        scores[name], lengths[name] = np.empty(n_episodes), np.empty(n_episodes, dtype=np.int64)
        for index, start in enumerate(range(0, n_episodes, chunk)):
            size = min(chunk, n_episodes - start)
            env = WildfireVecEnv(n_envs=size, **kwargs)
            fires_seed = chunk_seed(seed, index)
            policy = _build(spec, env, fires_seed if policy_seed is None else policy_seed)
            result = evaluate(policy, size, seed=fires_seed, env=env, progress_bar=progress_bar)
            assert result.fires is not None and np.array_equal(np.sort(result.fires), np.arange(size))
            scores[name][start + result.fires] = result.scores
            lengths[name][start + result.fires] = result.lengths
    return PairedComparison(scores=scores, lengths=lengths, seed=seed, env_kwargs=env_kwargs)
