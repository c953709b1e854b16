"""The extension points: a scenario, a heuristic or a reward component registered once is seen on every road."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from stable_baselines3 import DQN

import sb3_wildfire
from sb3_wildfire.envs import rewards, scenarios
from sb3_wildfire.envs.config import REWARD_COMPONENTS, WildfireConfig
from sb3_wildfire.envs.drones import MOVES, Drones
from sb3_wildfire.envs.simulator import REWARD_INFO_KEYS, WildfireSimulator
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
    from sb3_wildfire.algos.presets import sample_guidance_params
    from sb3_wildfire.cli import _parser, main
    from sb3_wildfire.evaluation.baselines import BASELINES, evaluate_baseline
    from sb3_wildfire.experiments.sweeps import Job, jobs_for
    from sb3_wildfire.guidance import GUIDES, check_guidance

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
            defaults="sb3_wildfire.algos.presets:dqn_defaults",
        )
    )
    yield "toy-dqn"
    algos.ALGORITHMS.pop("toy-dqn")  # the registry is read by reference: the entry leaves it, the dict stays


def test_a_registered_algorithm_trains_saves_loads_and_evaluates_on_every_road(toy_algorithm, tmp_path, capsys):
    from sb3_wildfire.algos import ALGOS, algo_names
    from sb3_wildfire.algos.presets import default_hyperparams
    from sb3_wildfire.cli import _parser, main
    from sb3_wildfire.runs.model_files import algo_of_model_file, load_model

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


# ---------------------------------------------------------------- reward components
def _proximity_values(config):
    return np.array([0.0, 0.01])


def _proximity_index(step):
    """1 where the drone is within 2 cells (Chebyshev) of its forest's ignition point."""
    distance = np.abs(step.drones.positions - step.ignition[:, None, :]).max(axis=-1)
    return distance <= 2


@pytest.fixture
def toy_component(monkeypatch):
    monkeypatch.setattr(rewards, "REWARD_COMPONENTS", dict(rewards.REWARD_COMPONENTS))
    rewards.register_reward_component(
        "proximity", _proximity_values, _proximity_index, description="+0.01 within 2 cells of the ignition point"
    )
    return "proximity"


def _towards_ignition(observations: np.ndarray) -> np.ndarray:
    """Return the move along the sign of each drone's offset to the ignition point (features 0 and 1), 0 on it."""
    signs = np.sign(observations[..., 0:2]).astype(np.int64)
    matches = np.all(MOVES[None, :, :] == signs.reshape(-1, 1, 2), axis=-1)
    return np.where(matches.any(axis=1), matches.argmax(axis=1), 0).reshape(signs.shape[:-1])


def test_a_registered_reward_component_is_in_the_pettingzoo_infos_and_rewards(toy_component):
    names = ("clean", "temperature", "help", toy_component)
    env = sb3_wildfire.parallel_env(grid_size=8, n_drones=3, max_cycles=60)
    assert env.unwrapped.config.reward_names == names and env.unwrapped.config.reward_weights == (1.0,) * 4
    observations, infos = env.reset(seed=3)
    assert all(info["reward_proximity"] == 0.0 for info in infos.values())
    seen = []
    for _ in range(6):
        actions = {agent: int(_towards_ignition(observations[agent])) for agent in env.agents}
        observations, reward, _, _, infos = env.step(actions)
        for agent in reward:
            parts = [infos[agent][f"reward_{name}"] for name in names]
            assert reward[agent] == ((parts[0] + parts[1]) + parts[2]) + parts[3]  # the weighted sum, weights 1
            seen.append(infos[agent]["reward_proximity"])
        if not env.agents:
            break
    assert set(seen) == {0.0, 0.01}  # far from the ignition point at first, within 2 cells after a few moves

    weighted = sb3_wildfire.parallel_env(grid_size=8, n_drones=3, max_cycles=60, reward_weights={"proximity": 0.0})
    observations, _ = weighted.reset(seed=3)
    while weighted.agents:
        observations, reward, _, _, infos = weighted.step(
            {a: int(_towards_ignition(observations[a])) for a in weighted.agents}
        )
        assert all(reward[a] == pytest.approx(sum(infos[a][f"reward_{n}"] for n in names[:3])) for a in reward)


def test_a_registered_reward_component_is_in_the_vector_env_infos_and_episode_sums(toy_component):
    env = sb3_wildfire.make_vec_env(n_envs=2, seed=0, grid_size=8, n_drones=2, max_cycles=12, reward_weights=(1, 1, 1, 2))
    assert env.reward_names == ("clean", "temperature", "help", toy_component)
    assert env.config.reward_weights == (1.0, 1.0, 1.0, 2.0)
    assert env.sim.drones.reward_table.shape == (60 * 2, 4) and env.sim.drones.reward_strides == (12, 6, 2, 1)
    observations = env.reset()
    sums = np.zeros(env.num_envs)
    finished = []
    for _ in range(12):
        observations, rewards_, dones, infos = env.step(_towards_ignition(observations))
        parts = np.array([[info[f"reward_{name}"] for name in env.reward_names] for info in infos])
        np.testing.assert_allclose(rewards_, parts @ [1.0, 1.0, 1.0, 2.0], rtol=1e-6, atol=1e-7)
        sums += parts[:, 3]
        finished += [(info["episode_components"], sums[slot]) for slot, info in enumerate(infos) if dones[slot]]
        sums[dones] = 0.0
    assert finished and all(list(components) == list(env.reward_names) for components, _ in finished)
    assert all(components["proximity"] == pytest.approx(total) for components, total in finished)
    assert any(components["proximity"] > 0 for components, _ in finished)


def test_a_registered_reward_component_is_in_the_evaluation_and_the_command_line(toy_component, capsys):
    from sb3_wildfire.cli import main
    from sb3_wildfire.evaluation.baselines import evaluate_baseline

    result = evaluate_baseline("greedy", 3, grid_size=8, max_cycles=40)
    assert result.components.shape == (3, 4) and result.component_names[-1] == toy_component
    summary = result.summary()
    assert summary["reward_proximity_mean"] == pytest.approx(result.components[:, 3].mean())
    assert list(summary)[-4:] == ["reward_clean_mean", "reward_temperature_mean", "reward_help_mean", "reward_proximity_mean"]
    assert "reward_proximity_mean" in evaluate_baseline("none", 2, grid_size=8).summary()

    assert main(["baseline", "--policy", "greedy", "--episodes", "2", "--grid-size", "8", "--max-cycles", "40"]) == 0
    line = next(line for line in capsys.readouterr().out.splitlines() if "components" in line)
    assert re.fullmatch(r"  components +clean -?\d\.\d{3}, temperature \S+, help \S+, proximity \d\.\d{3}", line)
    # a model's evaluation (the shipped model, on a small grid): the same summary line
    assert main(["evaluate", "--pretrained", "--episodes", "2", "--grid-size", "8", "--max-cycles", "40"]) == 0
    assert re.search(r"components +clean .*, help \S+, proximity \d\.\d{3}", capsys.readouterr().out)


def test_a_registered_reward_component_is_a_tensorboard_tag(toy_component, tmp_path):
    from stable_baselines3 import DQN
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    from sb3_wildfire.callbacks import WildfireMetricsCallback

    env = sb3_wildfire.make_vec_env(n_envs=2, seed=0, grid_size=8, max_cycles=30)
    model = DQN("MlpPolicy", env, seed=0, learning_starts=10_000, buffer_size=1_000, tensorboard_log=str(tmp_path))
    model.learn(400, callback=WildfireMetricsCallback())
    (events,) = list(tmp_path.rglob("events.out.tfevents.*"))
    acc = EventAccumulator(str(events.parent), size_guidance={"scalars": 0})
    acc.Reload()
    assert "wildfire/reward_proximity" in acc.Tags()["scalars"]
    team = np.array([e.value for e in acc.Scalars("wildfire/team_return")])
    parts = sum(np.array([e.value for e in acc.Scalars(f"wildfire/reward_{name}")]) for name in env.reward_names)
    np.testing.assert_allclose(team, parts, rtol=1e-4, atol=1e-4)  # the team return is the sum of the four


def test_an_env_keeps_the_reward_components_it_was_built_with(toy_component, monkeypatch):
    config = WildfireConfig(grid_size=8)
    monkeypatch.setattr(rewards, "REWARD_COMPONENTS", dict(rewards.REWARD_COMPONENTS))
    del rewards.REWARD_COMPONENTS[toy_component]
    assert WildfireConfig(grid_size=8).reward_names == REWARD_COMPONENTS  # built after: the registry now
    changed = config.replace(max_cycles=30)  # what set_max_cycles does: the components stay
    assert changed.reward_names == config.reward_names == (*REWARD_COMPONENTS, toy_component)
    assert changed.reward_weights == (1.0,) * 4


def test_reward_weights_match_the_components_by_position_or_name(toy_component):
    assert WildfireConfig().reward_weights == (1.0, 1.0, 1.0, 1.0)  # the default stops after the built-in three
    assert WildfireConfig(reward_weights=[2, 0, 1]).reward_weights == (2.0, 0.0, 1.0, 1.0)
    assert WildfireConfig(reward_weights=(2, 0, 1, -3)).reward_weights == (2.0, 0.0, 1.0, -3.0)
    assert WildfireConfig(reward_weights={"help": 0, "proximity": 5}).reward_weights == (1.0, 1.0, 0.0, 5.0)
    with pytest.raises(ValueError, match=r"sequence of 3 to 4 floats.*'proximity'"):
        WildfireConfig(reward_weights=(1, 1, 1, 1, 1))
    with pytest.raises(ValueError, match=r"unknown reward components \['heat'\]"):
        WildfireConfig(reward_weights={"heat": 1.0})
    with pytest.raises(ValueError, match=r"reward_weights\['proximity'\]"):
        WildfireConfig(reward_weights={"proximity": float("inf")})


def test_register_reward_component_refuses_bad_entries(toy_component):
    with pytest.raises(ValueError, match="already registered"):
        rewards.register_reward_component(toy_component, _proximity_values, _proximity_index)
    with pytest.raises(ValueError, match="lower-case"):
        rewards.register_reward_component("Near By", _proximity_values, _proximity_index)
    with pytest.raises(TypeError, match="`values` must be callable"):
        rewards.register_reward_component("near", None, _proximity_index)
    with pytest.raises(TypeError, match="`index` must be callable"):
        rewards.register_reward_component("near", _proximity_values, [0])
    assert list(rewards.REWARD_COMPONENTS) == [*REWARD_COMPONENTS, toy_component]
    replaced = rewards.register_reward_component("clean", _proximity_values, _proximity_index, overwrite=True)
    assert rewards.REWARD_COMPONENTS["clean"] is replaced and next(iter(rewards.REWARD_COMPONENTS)) == "clean"  # same place


def test_a_bad_reward_component_fails_naming_itself(toy_component):
    rewards.register_reward_component("flat", lambda config: np.zeros((2, 2)), _proximity_index)
    with pytest.raises(ValueError, match=r"'flat': `values\(config\)` must return a 1-D array"):
        sb3_wildfire.make_vec_env(grid_size=8)
    rewards.register_reward_component("flat", lambda config: [0.0, 1.0], lambda step: step.doused + 5, overwrite=True)
    env = sb3_wildfire.make_vec_env(grid_size=8)
    env.reset()
    with pytest.raises(ValueError, match=r"'flat': `index\(step\)` must return integers in \[0, 1\]"):
        env.step(np.zeros(env.num_envs, dtype=np.int64))
    rewards.register_reward_component("flat", lambda config: [0.0, 1.0], lambda step: step.doused[:, :1], overwrite=True)
    env = sb3_wildfire.make_vec_env(grid_size=8)
    env.reset()
    with pytest.raises(ValueError, match=r"of shape \(1, 5\), got int64 of shape \(1, 1\)"):
        env.step(np.zeros(env.num_envs, dtype=np.int64))


# the reward codes as they were written by hand before the registry: 6 * doused + 3 * hotter + help
def _hand_made_codes(drones, old_positions, old_cells, old_temperature, doused):
    flat_t = old_temperature.reshape(-1)
    offset = (np.arange(drones.n_forests) * drones.config.grid_size**2)[:, None]
    codes = doused * 6 + (flat_t[drones.window[:, :, 4]] > flat_t[offset + old_cells]) * 3
    if drones.n_drones > 1 and drones.config.help_feature:
        target = old_positions[np.arange(drones.n_forests)[:, None], drones.nearest]
        before = ((target - old_positions) ** 2).sum(axis=-1)
        after = ((target - drones.positions) ** 2).sum(axis=-1)
        codes += np.where(drones.help, np.where(after < before, 1, 2), 0)
    return codes


@pytest.mark.parametrize("n_drones", [1, 3])
def test_the_default_reward_table_and_codes_are_the_hand_made_ones(n_drones):
    drones = Drones(2, WildfireConfig(n_drones=n_drones))
    assert drones.reward_names == REWARD_COMPONENTS and drones.reward_counts == (10, 2, 3)
    assert drones.reward_strides == (6, 3, 1) and drones.reward_table.shape == (60, 3)
    m = n_drones
    for doused in range(10):
        for hotter in range(2):
            for help_ in range(3):
                row = drones.reward_table[6 * doused + 3 * hotter + help_]
                clean = doused / 5.0 if doused else -1.0 / (10 * m)
                assert row.tolist() == [clean, (0.0, 1.0 / (10 * m))[hotter], (0.0, 1.0 / m, -1.0 / m)[help_]]
    table = drones.reward_table
    assert drones.reward_values.tolist() == ((table[:, 0] + table[:, 1]) + table[:, 2]).tolist()  # bit for bit

    sim = WildfireSimulator(3, WildfireConfig(grid_size=10, n_drones=n_drones, max_cycles=60), np.random.default_rng(0))
    reward_codes = sim.drones.reward_codes
    compared = []

    def spy(old_positions, old_cells, old_temperature, doused, ignition=None):
        codes = reward_codes(old_positions, old_cells, old_temperature, doused, ignition)
        compared.append((codes, _hand_made_codes(sim.drones, old_positions, old_cells, old_temperature, doused)))
        return codes

    sim.drones.reward_codes = spy  # type: ignore[method-assign]
    sim.reset()
    rng = np.random.default_rng(1)
    for _ in range(60):
        sim.step(rng.integers(8, size=(3, n_drones)))
    for codes, hand_made in compared:
        assert codes.dtype == np.int64
        np.testing.assert_array_equal(codes, hand_made)
    assert len(np.unique(np.concatenate([codes.ravel() for codes, _ in compared]))) > 3
