"""The extension points: a scenario registered once is seen on every road; reward weights reach every face."""

from __future__ import annotations

import json

import numpy as np
import pytest
from stable_baselines3 import DQN

import sb3_wildfire
from sb3_wildfire.envs import scenarios
from sb3_wildfire.envs.config import REWARD_COMPONENTS, WildfireConfig
from sb3_wildfire.envs.simulator import REWARD_INFO_KEYS
from tests.conftest import tiny_run


# ---------------------------------------------------------------- scenarios
@pytest.fixture
def toy_scenario():
    scenarios.register_scenario("toy-breeze", {"wind_speed": 3.0, "grid_size": 12})
    yield "toy-breeze"
    scenarios.SCENARIOS.pop("toy-breeze")  # registries are read by reference: the entry leaves, the dict stays


def test_a_registered_scenario_is_seen_by_every_face(toy_scenario):
    assert sb3_wildfire.parallel_env(scenario=toy_scenario).unwrapped.config.wind_speed == 3.0
    vec = sb3_wildfire.make_vec_env(n_envs=2, seed=0, scenario=toy_scenario)
    assert vec.config.wind_speed == 3.0 and vec.config.grid_size == 12
    assert scenarios.scenario_kwargs(toy_scenario, {"grid_size": 16}) == {"wind_speed": 3.0, "grid_size": 16}


def test_a_registered_scenario_is_a_choice_of_the_command_line(toy_scenario, tmp_path, capsys):
    from sb3_wildfire.cli import _parser, main

    subparsers = _parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    for command in ("train", "evaluate", "baseline"):
        assert toy_scenario in subparsers[command].format_help(), command
    assert main(["baseline", "--policy", "greedy", "--episodes", "2", "--scenario", toy_scenario, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["episodes"] == 2 and summary["env_kwargs"] == {"wind_speed": 3.0, "grid_size": 12}


def test_register_scenario_refuses_bad_entries(toy_scenario):
    with pytest.raises(ValueError, match="already registered"):
        scenarios.register_scenario(toy_scenario, {})
    with pytest.raises(ValueError, match="env_kwargs key"):
        scenarios.register_scenario("toy-2", {"grid": 3})
    with pytest.raises(ValueError, match="grid_size"):
        scenarios.register_scenario("toy-2", {"grid_size": 3})
    with pytest.raises(ValueError, match="lower-case"):
        scenarios.register_scenario("Toy 2", {})
    assert "toy-2" not in scenarios.SCENARIOS
    scenarios.register_scenario(toy_scenario, {"moisture": 0.2}, overwrite=True)
    assert scenarios.SCENARIOS[toy_scenario] == {"moisture": 0.2}


# ---------------------------------------------------------------- reward weights
def _play(env_kwargs: dict, steps: int = 30) -> tuple[np.ndarray, np.ndarray]:
    env = sb3_wildfire.make_vec_env(n_envs=3, seed=4, **env_kwargs)
    rng = np.random.default_rng(0)
    env.reset()
    rewards, components = [], []
    for _ in range(steps):
        _, reward, _, infos = env.step(rng.integers(8, size=env.num_envs))
        rewards.append(reward)
        components.append([[info[key] for key in REWARD_INFO_KEYS] for info in infos])
    return np.asarray(rewards), np.asarray(components)


def test_the_default_reward_is_the_plain_sum_of_the_components():
    assert WildfireConfig().reward_weights == (1.0, 1.0, 1.0)
    rewards, components = _play({})
    np.testing.assert_array_equal(rewards, (components[..., 0] + components[..., 1] + components[..., 2]).astype(np.float32))


def test_reward_weights_weigh_the_reward_and_leave_the_infos_unweighted():
    weights = (2.0, 0.0, -1.5)
    rewards, components = _play({"reward_weights": weights})
    plain_rewards, plain_components = _play({})
    np.testing.assert_array_equal(components, plain_components)  # the same fires, the same components
    np.testing.assert_allclose(rewards, components @ np.array(weights), rtol=1e-6, atol=1e-7)
    assert not np.allclose(rewards, plain_rewards)

    env = sb3_wildfire.parallel_env(reward_weights=[0.0, 1.0, 0.0])  # a list is accepted and kept as a tuple
    assert env.unwrapped.config.reward_weights == (0.0, 1.0, 0.0)
    env.reset(seed=1)
    _, reward, _, _, infos = env.step({agent: 3 for agent in env.agents})
    assert all(reward[agent] == infos[agent]["reward_temperature"] for agent in env.agents)


@pytest.mark.parametrize(
    ("value", "match"),
    [
        ((1.0, 1.0), "sequence of 3"),
        ("abc", "sequence of 3"),
        ((1.0, float("nan"), 1.0), r"reward_weights\[1\]"),
        ((1, 1, 1e3), r"\[2\]"),
    ],
)
def test_bad_reward_weights_are_refused(value, match):
    with pytest.raises((TypeError, ValueError), match=match):
        sb3_wildfire.parallel_env(reward_weights=value)


def test_reward_weights_from_the_command_line_and_in_a_run(tmp_path):
    from sb3_wildfire.cli import _parser

    args = _parser().parse_args(["train", "--reward-weights", "1", "0", "0.5"])
    assert args.reward_weights == [1.0, 0.0, 0.5]
    model, run_dir = tiny_run(tmp_path, env_kwargs={"grid_size": 8, "max_cycles": 40, "reward_weights": (1.0, 0.0, 0.5)})
    config = json.loads((run_dir / "config.json").read_text())
    assert tuple(config["env_kwargs"]["reward_weights"]) == (1.0, 0.0, 0.5)
    assert model.get_env().config.reward_weights == (1.0, 0.0, 0.5)
    assert len(REWARD_COMPONENTS) == 3


# ---------------------------------------------------------------- heuristics
class _EastPolicy:
    """A toy heuristic: every drone moves right."""

    def __init__(self, seed=None):
        self.rng = np.random.default_rng(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        observation = np.asarray(observation)
        return np.full(observation.shape[:-1], 3, dtype=np.int64), None


@pytest.fixture
def toy_heuristic():
    from sb3_wildfire.envs import heuristics

    heuristics.register_heuristic("east", lambda env, seed: _EastPolicy(seed), description="every drone moves right")
    yield "east"
    heuristics.HEURISTICS.pop("east")


def test_a_registered_heuristic_is_a_baseline_a_guide_and_a_search_choice(toy_heuristic, capsys):
    from sb3_wildfire.baselines import BASELINES, evaluate_baseline
    from sb3_wildfire.cli import _parser, main
    from sb3_wildfire.experiments.sweeps import Job, jobs_for
    from sb3_wildfire.guidance import GUIDES, check_guidance
    from sb3_wildfire.hyperparams import sample_guidance_params

    assert toy_heuristic in BASELINES and toy_heuristic in GUIDES
    assert evaluate_baseline(toy_heuristic, 2, grid_size=12).scores.shape == (2,)
    assert main(["baseline", "--policy", toy_heuristic, "--episodes", "2", "--grid-size", "12", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["policy"] == toy_heuristic
    subparsers = _parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    assert toy_heuristic in subparsers["train"].format_help()  # a --guide choice
    assert check_guidance(guide=toy_heuristic, demo_fires=1)["guide"] == toy_heuristic
    assert Job(experiment="algorithms", config="x", seed=0, algo="baseline", policy=toy_heuristic).policy == toy_heuristic
    assert any(job.policy == toy_heuristic for job in jobs_for("algorithms", seeds=[0]))

    class Trial:  # the part of an Optuna trial the sampler uses: the guide's choices are the registry's
        def suggest_categorical(self, name, choices):
            self.choices = choices
            return "none"

    trial = Trial()
    sample_guidance_params(trial)
    assert toy_heuristic in trial.choices


def test_a_registered_heuristic_guides_exploration_and_plays_the_demonstrations(toy_heuristic):
    from sb3_wildfire.guidance import GuidedDQN

    env = sb3_wildfire.make_vec_env(n_envs=1, seed=0, grid_size=8, max_cycles=30)
    model = GuidedDQN(
        "MlpPolicy",
        env,
        guide=toy_heuristic,
        demo_fires=2,
        seed=0,
        learning_starts=50,
        buffer_size=500,
        policy_kwargs={"net_arch": [8]},
    )
    model.learn(60)
    buffer = model.replay_buffer
    assert buffer.n_demos > 0 and set(np.unique(buffer.demo_actions[: buffer.n_demos]).tolist()) == {3}


def test_register_heuristic_refuses_bad_entries(toy_heuristic):
    from sb3_wildfire.envs.heuristics import register_heuristic

    with pytest.raises(ValueError, match="already registered"):
        register_heuristic(toy_heuristic, lambda env, seed: _EastPolicy(seed))
    with pytest.raises(ValueError, match="'none' is the fire without drones"):
        register_heuristic("none", lambda env, seed: _EastPolicy(seed))
    with pytest.raises(TypeError, match="callable"):
        register_heuristic("west", None)


# ---------------------------------------------------------------- algorithms
class ToyDQN(DQN):
    """A toy algorithm for the registry test: SB3's DQN under another name."""


@pytest.fixture
def toy_algorithm():
    from sb3_wildfire import algos

    algos.register_algorithm(
        algos.Algorithm(
            "toy-dqn",
            __name__,
            "ToyDQN",
            data_keys=algos.OFF_POLICY_DATA_KEYS,
            pickled_classes={"stable_baselines3.dqn.policies": frozenset({"DQNPolicy"})},
            defaults="sb3_wildfire.hyperparams:dqn_defaults",
        )
    )
    yield "toy-dqn"
    algos.ALGORITHMS.pop("toy-dqn")  # the registry is read by reference: the entry leaves it, the dict stays


def test_a_registered_algorithm_trains_saves_loads_and_evaluates_on_every_road(toy_algorithm, tmp_path, capsys):
    from sb3_wildfire.algos import ALGOS, algo_names
    from sb3_wildfire.cli import _parser, main
    from sb3_wildfire.hyperparams import default_hyperparams
    from sb3_wildfire.model_files import algo_of_model_file, load_model

    assert toy_algorithm in algo_names() and ALGOS[toy_algorithm] is ToyDQN
    assert default_hyperparams(toy_algorithm, "tuned", 1_000).keys() == default_hyperparams("dqn", "tuned", 1_000).keys()
    subparsers = _parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    assert toy_algorithm in subparsers["train"].format_help()
    _, run_dir = tiny_run(tmp_path, algo=toy_algorithm)
    assert run_dir.name == f"{toy_algorithm}_1" and json.loads((run_dir / "config.json").read_text())["algo"] == toy_algorithm
    final = run_dir / "final_model.zip"
    assert algo_of_model_file(final) == toy_algorithm  # from the model's own record
    assert isinstance(load_model(final), ToyDQN)
    assert main(["evaluate", str(final), "--episodes", "2", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 2


def test_register_algorithm_refuses_bad_entries(toy_algorithm):
    from sb3_wildfire.algos import Algorithm, register_algorithm

    with pytest.raises(ValueError, match="already registered"):
        register_algorithm(Algorithm(toy_algorithm, __name__, "ToyDQN"))
    with pytest.raises(ValueError, match="`guides` must name a registered algorithm"):
        register_algorithm(Algorithm("guided-toy", __name__, "ToyDQN", guides="nope"))
    with pytest.raises(TypeError, match="Algorithm entry"):
        register_algorithm({"name": "x"})  # type: ignore[arg-type]
