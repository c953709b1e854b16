"""Golden trajectories: the default model, the shipped MADQN and a short seeded training, held against stored arrays.

Every figure in docs/results/ and the shipped models were made with this model. The arrays under
``tests/data/golden/`` were recorded from it; any change that alters one fire, one drone position, one action of the
shipped model or the outcome of a seeded training run fails here. A change meant to alter the model must say so and
record the arrays again on purpose: ``python tests/test_golden.py --record``.

What is compared how. The fire's cells, the drones' positions, the shipped model's actions, the fire lengths and the
terminations are integers or booleans that follow from the rules alone, so they are compared exactly. Temperatures,
observations, rewards, scores and network weights are floats whose last bits follow the CPU's BLAS kernel (the
temperature filter is a float32 matrix product), so they are compared with tolerances: a suite run on another
machine, or with another OpenBLAS kernel (``OPENBLAS_CORETYPE``), passes. Bit-for-bit equality is checked only where
it is promised: the same trace played twice in one process.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

import sb3_wildfire

GOLDEN_DIR = Path(__file__).parent / "data" / "golden"

#: the float entries and their tolerances (relative, absolute); every other entry is compared exactly
TOLERANCES = {
    "density": (1e-9, 1e-9),
    "temperature": (1e-4, 1e-4),
    "observations": (1e-4, 1e-4),
    "terminal_observations": (1e-4, 1e-4),
    "rewards": (1e-6, 1e-6),
    "components": (1e-6, 1e-6),
    "scores": (1e-6, 1e-6),
    "final_info": (1e-6, 1e-6),
    # an evaluation of a barely trained network follows its near-tied greedy actions: another BLAS kernel moved
    # one 8-fire mean by 0.026
    "eval_scores": (0.0, 0.05),
}
#: The weights of the seeded training run are compared as one vector: the norm of the difference over the norm of the
#: recorded weights. A seeded training run repeats bit for bit on one machine and stack; on another BLAS kernel its
#: near-tied greedy actions can flip and it takes a slightly other path (OpenBLAS's Sandybridge kernel moved the
#: weights by 0.0015 of their norm), while the smallest change of the learner moves them by far more (gamma 0.9 to
#: 0.895: 0.05; learning rate 1e-4 to 1.05e-4: 0.06).
WEIGHT_RELATIVE_TOLERANCE = 0.01

#: every :data:`TEMPERATURE_STRIDE`-th temperature field of a fire is stored (and the last one); the drones'
#: observations carry the local temperatures of every step
TEMPERATURE_STRIDE = 10

#: (env keywords, seed) of the PettingZoo fires
PARALLEL_ENV_CASES = [
    ((), 0),
    ((), 1),
    ((), 2),
    ((("help_feature", False),), 3),
    ((("log_temperature", False),), 4),
    ((("n_drones", 1),), 5),
    ((("grid_size", 17), ("n_drones", 3), ("max_cycles", 60)), 6),
]
FINAL_INFO_KEYS = ("reward_clean", "reward_temperature", "reward_help", "score", "burned_fraction", "episode_length")
COMPONENT_KEYS = ("reward_clean", "reward_temperature", "reward_help")


def _case_name(kwargs: tuple, seed: int) -> str:
    return "parallel_" + "_".join([f"{key}-{value}" for key, value in kwargs] + [f"seed{seed}"])


def parallel_env_trace(seed: int, **env_kwargs) -> dict[str, np.ndarray]:
    """Play one fire of the PettingZoo env with seeded random actions and return every step of it as arrays."""
    env = sb3_wildfire.parallel_env(**env_kwargs)
    actions_rng = np.random.default_rng(10_000 + seed)
    observations, _ = env.reset(seed=seed)
    base = env.unwrapped
    agents = env.possible_agents
    trace: dict[str, list] = {key: [] for key in ("cells", "positions", "observations", "temperature", "actions")}
    trace.update({key: [] for key in ("rewards", "components", "dones")})
    density = base.density.copy()

    def record_state(step: int) -> None:
        trace["cells"].append(base.cells.copy())
        trace["positions"].append(base.drone_positions.copy())
        trace["observations"].append(np.stack([observations[agent] for agent in agents]))
        if step % TEMPERATURE_STRIDE == 0:
            trace["temperature"].append(base.temperature.copy())

    record_state(0)
    steps = 0
    infos: dict = {}
    while env.agents:
        actions = actions_rng.integers(8, size=len(env.agents))
        trace["actions"].append(actions)
        observations, rewards, terminations, truncations, infos = env.step(
            dict(zip(env.agents, actions.tolist(), strict=True))
        )
        steps += 1
        record_state(steps)
        trace["rewards"].append([rewards[agent] for agent in agents])
        trace["components"].append([[infos[agent][key] for key in COMPONENT_KEYS] for agent in agents])
        trace["dones"].append([terminations[agent] for agent in agents] + [truncations[agent] for agent in agents])
    if steps % TEMPERATURE_STRIDE:
        trace["temperature"].append(base.temperature.copy())
    arrays = {key: np.asarray(value) for key, value in trace.items()}
    arrays["density"] = density
    arrays["length"] = np.asarray(steps)
    arrays["final_info"] = np.array([infos["drone_0"][key] for key in FINAL_INFO_KEYS], dtype=np.float64)
    return arrays


def vector_env_trace() -> dict[str, np.ndarray]:
    """Step the vector env (4 forests, seed 3) 400 times with seeded random actions, through resets of finished fires."""
    env = sb3_wildfire.make_vec_env(n_envs=4, seed=3)
    rng = np.random.default_rng(7)
    observations = [env.reset()]
    actions_seen, rewards_seen, dones_seen, scores, terminal = [], [], [], [], []
    for _ in range(400):
        actions = rng.integers(8, size=env.num_envs)
        step_observations, rewards, dones, infos = env.step(actions)
        actions_seen.append(actions)
        observations.append(step_observations)
        rewards_seen.append(rewards)
        dones_seen.append(dones)
        terminal += [info["terminal_observation"] for info in infos if "terminal_observation" in info]
        scores += [info["score"] for info in infos if "score" in info]
    return {
        "actions": np.asarray(actions_seen),
        "observations": np.asarray(observations),
        "rewards": np.asarray(rewards_seen),
        "dones": np.asarray(dones_seen),
        "scores": np.asarray(scores),
        "terminal_observations": np.asarray(terminal),
    }


def shipped_model_trace() -> dict[str, np.ndarray]:
    """Let the shipped calm model act greedily on 8 forests (seed 11) for 200 steps: its actions and final scores."""
    from stable_baselines3 import DQN

    model = DQN.load(sb3_wildfire.pretrained_model_path(), device="cpu")
    env = sb3_wildfire.make_vec_env(n_envs=8, seed=11)
    observations = env.reset()
    actions_seen, scores = [], []
    for _ in range(200):
        actions, _ = model.predict(observations, deterministic=True)
        actions_seen.append(actions)
        observations, _, dones, infos = env.step(actions)
        scores += [info["score"] for info, done in zip(infos[:: env.n_drones], dones[:: env.n_drones], strict=True) if done]
    return {"actions": np.asarray(actions_seen), "scores": np.asarray(scores)}


def training_trace(output: Path) -> dict[str, np.ndarray]:
    """Train the default MADQN for 4,000 timesteps (seed 5) with two 8-fire evaluations: its weights and evaluations."""
    from sb3_wildfire.train import train

    model, run_dir = train(
        total_timesteps=4_000, seed=5, output=output, checkpoint_freq=0, eval_freq=2_000, eval_episodes=8, verbose=0
    )
    evaluations = np.load(run_dir / "eval" / "evaluations.npz")
    # the target network is still its initial copy after 4,000 timesteps (it syncs every 20,000): the online one is kept
    arrays = {f"weight_{name}": parameter.detach().numpy().copy() for name, parameter in model.q_net.named_parameters()}
    arrays["eval_timesteps"] = evaluations["timesteps"]
    arrays["eval_scores"] = evaluations["score_mean"]
    arrays["num_timesteps"] = np.asarray(model.num_timesteps)
    return arrays


def _load(name: str) -> dict[str, np.ndarray]:
    with np.load(GOLDEN_DIR / f"{name}.npz", allow_pickle=False) as stored:
        return {key: stored[key] for key in stored.files}


def assert_matches_golden(name: str, arrays: dict[str, np.ndarray]) -> None:
    """Compare a trace with its stored arrays: integers and booleans exactly, floats within their tolerances."""
    expected = _load(name)
    assert sorted(arrays) == sorted(expected), f"{name}: entries differ"
    for key in sorted(expected):
        actual, wanted = arrays[key], expected[key]
        message = f"{name}: {key!r} differs from the recorded model"
        assert actual.shape == wanted.shape, f"{message} (shape {actual.shape}, recorded {wanted.shape})"
        assert actual.dtype == wanted.dtype, f"{message} (dtype {actual.dtype}, recorded {wanted.dtype})"
        if key.startswith("weight_"):
            continue
        if key in TOLERANCES:
            rtol, atol = TOLERANCES[key]
            np.testing.assert_allclose(actual, wanted, rtol=rtol, atol=atol, err_msg=message)
        else:
            assert np.issubdtype(wanted.dtype, np.integer) or wanted.dtype == bool, f"{key!r} is a float without tolerance"
            np.testing.assert_array_equal(actual, wanted, err_msg=message)
    weights = sorted(key for key in expected if key.startswith("weight_"))
    if weights:
        actual_vector = np.concatenate([arrays[key].ravel() for key in weights]).astype(np.float64)
        wanted_vector = np.concatenate([expected[key].ravel() for key in weights]).astype(np.float64)
        drift = np.linalg.norm(actual_vector - wanted_vector) / np.linalg.norm(wanted_vector)
        assert drift <= WEIGHT_RELATIVE_TOLERANCE, f"{name}: weights moved by {drift:.3g} of their norm"


@pytest.mark.parametrize(("kwargs", "seed"), PARALLEL_ENV_CASES, ids=[_case_name(*case) for case in PARALLEL_ENV_CASES])
def test_parallel_env_fires_are_unchanged(kwargs, seed):
    assert_matches_golden(_case_name(kwargs, seed), parallel_env_trace(seed, **dict(kwargs)))


def test_vector_env_steps_are_unchanged():
    trace = vector_env_trace()
    assert len(trace["scores"]) >= 6  # the trace covers resets of finished forests
    assert_matches_golden("vector_env", trace)


def test_shipped_model_acts_as_it_did():
    trace = shipped_model_trace()
    assert_matches_golden("shipped_model", trace)
    assert len(trace["scores"]) == 80
    assert float(np.mean(trace["scores"])) == pytest.approx(0.948376, abs=1e-6)


def test_seeded_training_is_unchanged(tmp_path):
    import torch

    assert_matches_golden("training", training_trace(tmp_path))
    assert torch.get_num_threads() == 1


def test_a_fire_repeats_bit_for_bit_in_one_process():
    first, second = parallel_env_trace(0), parallel_env_trace(0)
    assert sorted(first) == sorted(second)
    for key in first:
        assert first[key].dtype == second[key].dtype and first[key].tobytes() == second[key].tobytes(), key


def test_the_golden_comparison_catches_a_change_of_the_model(monkeypatch):
    """A one-line change to a rule (the burn-out probability) changes the cells, and the comparison fails."""
    from sb3_wildfire.envs.config import WildfireConfig

    original = WildfireConfig.__init__

    def faster_burnout(self, *args, **kwargs):
        original(self, *args, **kwargs)
        object.__setattr__(self, "burnout_rate", 0.11)

    monkeypatch.setattr(WildfireConfig, "__init__", faster_burnout)
    with pytest.raises(AssertionError, match="differs from the recorded model"):
        assert_matches_golden(_case_name(*PARALLEL_ENV_CASES[0]), parallel_env_trace(0))


def record(output_dir: Path = GOLDEN_DIR) -> None:
    """Record every golden trace anew (a deliberate change of the model), under ``output_dir``."""
    import tempfile

    import torch

    torch.set_num_threads(1)
    output_dir.mkdir(parents=True, exist_ok=True)
    traces = {_case_name(kwargs, seed): parallel_env_trace(seed, **dict(kwargs)) for kwargs, seed in PARALLEL_ENV_CASES}
    traces["vector_env"] = vector_env_trace()
    traces["shipped_model"] = shipped_model_trace()
    with tempfile.TemporaryDirectory() as scratch:
        traces["training"] = training_trace(Path(scratch))
    for name, arrays in traces.items():
        np.savez_compressed(output_dir / f"{name}.npz", **arrays)
        print(f"{name}: {', '.join(sorted(arrays))}")


if __name__ == "__main__":
    if sys.argv[1:2] != ["--record"]:
        sys.exit("usage: python tests/test_golden.py --record [FOLDER]   (records the golden arrays anew)")
    record(Path(sys.argv[2]) if len(sys.argv) > 2 else GOLDEN_DIR)
