"""Heuristic baselines with SB3's ``predict`` signature, so ``evaluate_policy`` and our ``evaluate`` take them.

- ``none``: the fire with no drones at all (:func:`evaluate_no_drones`; it is not a drone policy).
- :class:`RandomPolicy`: uniform random moves.
- :class:`GreedyPolicy`: local, from each drone's own observation only: step to the hottest cell of the
  3x3 temperature map (ties broken at random); where the map is flat (nothing warm in sight), head for the
  ignition point.
- :class:`OraclePolicy`: full map: every drone steps towards the nearest burning cell of its forest
  (Chebyshev distance, as moves are 8-connected), reading the simulator's cells directly.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from sb3_wildfire.common.validation import check_choice, check_int, check_seed
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.drones import MOVES, N_ACTIONS, WINDOW
from sb3_wildfire.envs.forest import BURNING
from sb3_wildfire.envs.simulator import WildfireSimulator
from sb3_wildfire.evaluation import EVAL_SEED, MAX_PARALLEL, EvaluationResult, batch_forests, check_episodes, evaluate

if TYPE_CHECKING:
    from sb3_wildfire.envs.vec_env import WildfireVecEnv

__all__ = [
    "BASELINES",
    "BaselinePolicy",
    "GreedyPolicy",
    "OraclePolicy",
    "RandomPolicy",
    "evaluate_baseline",
    "evaluate_no_drones",
    "make_baseline",
]

BASELINES = ("none", "random", "greedy", "oracle")

#: Index of each move's target cell in the row-major 3x3 window.
_MOVE_TO_WINDOW = np.array([[tuple(w) for w in WINDOW].index(tuple(m)) for m in MOVES])
#: Action for each sign of (row change, column change), indexed by ``sign + 1``.
_ACTION_FOR_SIGN = np.full((3, 3), -1, dtype=np.int64)
for _action, (_dr, _dc) in enumerate(MOVES):
    _ACTION_FOR_SIGN[_dr + 1, _dc + 1] = _action


class BaselinePolicy:
    """The ``predict`` every baseline shares: ``(observation[s]) -> (actions, None)``, as SB3's models return.

    :param seed: seed of the policy's own generator (``None``: fresh entropy)
    """

    def __init__(self, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(check_seed("seed", seed))

    def predict(
        self, observation: Any, state: Any = None, episode_start: Any = None, deterministic: bool = False
    ) -> tuple[np.ndarray, None]:
        observation = np.asarray(observation, dtype=np.float32)
        single = observation.ndim == 1
        actions = self._act(observation.reshape(-1, observation.shape[-1]))
        return (actions[0] if single else actions), None

    def _act(self, observations: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _towards(self, delta: np.ndarray) -> np.ndarray:
        """Return the action moving by ``sign(delta)``; a random move where ``delta`` is 0 on both axes."""
        sign = np.sign(delta).astype(np.int64)
        actions = _ACTION_FOR_SIGN[sign[:, 0] + 1, sign[:, 1] + 1]
        still = actions < 0
        actions[still] = self.rng.integers(N_ACTIONS, size=int(still.sum()))
        return actions


class RandomPolicy(BaselinePolicy):
    """Uniform random moves for every drone.

    :param seed: seed of the policy's own generator
    """

    def _act(self, observations: np.ndarray) -> np.ndarray:
        return self.rng.integers(N_ACTIONS, size=len(observations))


class GreedyPolicy(BaselinePolicy):
    """Each drone steps to the hottest cell of its 3x3 map; on a flat map it heads for the ignition point.

    Uses only the drone's own 15 features (features 6-14 are the map, 0-1 the offset to the ignition point).

    :param seed: seed of the tie-breaking generator
    """

    def _act(self, observations: np.ndarray) -> np.ndarray:
        targets = observations[:, 6:15][:, _MOVE_TO_WINDOW]  # the 8 cells the moves lead to
        best = targets.max(axis=1, keepdims=True)
        noise = self.rng.random(targets.shape)
        actions = np.argmax(np.where(targets >= best, noise, -1.0), axis=1)
        flat = np.all(observations[:, 6:15] == 0, axis=1)
        if flat.any():
            actions[flat] = self._towards(observations[flat, 0:2])
        return actions


class OraclePolicy(BaselinePolicy):
    """Every drone heads for the nearest burning cell of its forest, seen on the full map.

    It reads the simulator of ``env`` (a :class:`~sb3_wildfire.envs.vec_env.WildfireVecEnv`), so pass the same env to
    the evaluation. Observations only fix the batch size.

    :param env: the vector env whose forests the drones fly over
    :param seed: seed of the tie-breaking generator
    """

    def __init__(self, env: WildfireVecEnv, seed: int | None = None) -> None:
        super().__init__(seed)
        self.env = env

    def _act(self, observations: np.ndarray) -> np.ndarray:
        sim = self.env.sim
        if len(observations) != sim.n_forests * sim.drones.n_drones:
            raise ValueError(
                f"OraclePolicy expects {sim.n_forests * sim.drones.n_drones} observations, got {len(observations)}"
            )
        positions = sim.drones.positions  # (forests, drones, 2)
        delta = np.zeros_like(positions)
        for forest in range(sim.n_forests):
            burning = np.argwhere(sim.forest.cells[forest] == BURNING)
            if len(burning) == 0:
                continue
            offsets = burning[None, :, :] - positions[forest][:, None, :]  # (drones, burning, 2)
            nearest = np.abs(offsets).max(axis=-1).argmin(axis=1)
            delta[forest] = offsets[np.arange(len(nearest)), nearest]
        return self._towards(delta.reshape(-1, 2))


def make_baseline(name: str, env: WildfireVecEnv | None = None, seed: int | None = None) -> BaselinePolicy:
    """Return the drone policy called ``name`` (``random``, ``greedy`` or ``oracle``; the oracle needs ``env``)."""
    if name == "random":
        return RandomPolicy(seed)
    if name == "greedy":
        return GreedyPolicy(seed)
    if name == "oracle":
        if env is None:
            raise ValueError("the oracle reads the full map: pass the `env` it will be evaluated on")
        return OraclePolicy(env, seed)
    raise ValueError(f"`name` must be one of {list(BASELINES[1:])} (or 'none', see evaluate_no_drones), got {name!r}")


def evaluate_no_drones(n_episodes: int = 200, *, seed: int | None = EVAL_SEED, **env_kwargs: Any) -> EvaluationResult:
    """Score the fire with no drones: ``n_episodes`` fires burning out on their own (or cut at ``max_cycles``).

    Fires are played in batches of :func:`~sb3_wildfire.evaluation.batch_forests` forests (all at once up
    to 4,096 fires at grid 32), so memory does not grow with ``n_episodes``.
    """
    n_episodes = check_episodes(n_episodes)
    config = WildfireConfig(**{**env_kwargs, "n_drones": 0})
    rng = np.random.default_rng(check_seed("seed", seed))
    batch = batch_forests(n_episodes, config.grid_size, max_parallel=n_episodes)
    scores = np.zeros(n_episodes)
    lengths = np.zeros(n_episodes, dtype=np.int64)
    for start in range(0, n_episodes, batch):
        size = min(batch, n_episodes - start)
        sim = WildfireSimulator(size, config, rng)
        sim.reset()
        done = np.zeros(size, dtype=bool)
        no_actions = np.zeros((size, 0), dtype=np.int64)
        while not done.all():
            result = sim.step(no_actions)
            finished = (result.terminated | result.truncated) & ~done
            scores[start : start + size][finished] = result.scores[finished]
            lengths[start : start + size][finished] = result.lengths[finished]
            done |= finished
    return EvaluationResult(
        scores=scores, lengths=lengths, team_returns=np.zeros(n_episodes), components=np.zeros((n_episodes, 3))
    )


def evaluate_baseline(
    name: str,
    n_episodes: int = 200,
    *,
    seed: int | None = EVAL_SEED,
    policy_seed: int | None = None,
    max_parallel: int = MAX_PARALLEL,
    **env_kwargs: Any,
) -> EvaluationResult:
    """Score the baseline ``name`` on ``n_episodes`` fires: what ``sb3-wildfire baseline`` prints.

    :param name: one of :data:`BASELINES`
    :param n_episodes: number of fires
    :param seed: seed of the fires
    :param policy_seed: seed of the policy's own generator (``seed`` when ``None``); ``none`` has no policy
        and ignores it
    :param max_parallel: most forests stepped at once (``none`` steps all ``n_episodes`` together)
    :param env_kwargs: environment keywords
    """
    check_choice("name", name, BASELINES)
    max_parallel = check_int("max_parallel", max_parallel, 1)
    check_seed("policy_seed", policy_seed)
    if name == "none":
        return evaluate_no_drones(n_episodes, seed=seed, **env_kwargs)
    from sb3_wildfire.envs.vec_env import WildfireVecEnv

    n_episodes = check_episodes(n_episodes)
    grid_size = WildfireConfig(**env_kwargs).grid_size
    env = WildfireVecEnv(n_envs=batch_forests(n_episodes, grid_size, max_parallel), **env_kwargs)
    policy = make_baseline(name, env=env, seed=seed if policy_seed is None else policy_seed)
    return evaluate(policy, n_episodes, seed=seed, env=env)
