"""The registry of observations: the built-in two, its checks, and a new observation as one registration on every road."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest
from conftest import train_and_resume_exactly
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import api_test, parallel_api_test

from sb3_wildfire import make_vec_env, parallel_env
from sb3_wildfire.cli import main
from sb3_wildfire.envs import observations
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.gymnasium_env import WildfireJointEnv
from sb3_wildfire.envs.observations import (
    OBSERVATIONS,
    features_space,
    register_observation,
)
from sb3_wildfire.envs.pettingzoo_env import env as aec_env
from sb3_wildfire.envs.vec_env import MixedWildfireVecEnv, WildfireVecEnv
from sb3_wildfire.evaluation import evaluate
from sb3_wildfire.evaluation.episodes import record_episode
from sb3_wildfire.runs.train import train

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")

SMALL = {"grid_size": 8, "max_cycles": 12}


# --------------------------------------------------------------- two toy observations, one registration each
def burning_fraction(sim, forests):
    """Each forest's fraction of burning cells, ``(n_forests,)`` float32."""
    cells = sim.forest.cells if forests is None else sim.forest.cells[forests]
    return (cells == 1).reshape(len(cells), -1).mean(axis=1).astype(np.float32)


def box_space(config):
    features = features_space(config)
    low, high = np.append(features.low, np.float32(0.0)), np.append(features.high, np.float32(1.0))
    return spaces.Box(low=low, high=high, dtype=np.float32)


def box_observe(sim, forests, features):
    """Return the paper's features, then the fraction of the forest burning."""
    fraction = np.broadcast_to(burning_fraction(sim, forests)[:, None, None], (*features.shape[:2], 1))
    return np.concatenate([features, fraction], axis=-1)


def box_rescale(batch, factor):
    return observations.rescale_features(batch, factor)


def dict_space(config):
    size = config.grid_size
    return spaces.Dict(
        {"features": features_space(config), "burning": spaces.Box(0.0, 1.0, (1, size, size), dtype=np.float32)}
    )


def dict_observe(sim, forests, features):
    """Return the paper's features beside the map of burning cells (the same for every drone of a forest)."""
    cells = sim.forest.cells if forests is None else sim.forest.cells[forests]
    burning = (cells == 1).astype(np.float32)[:, None, None]  # (n_forests, 1, 1, N, N)
    return {"features": features, "burning": np.broadcast_to(burning, (*features.shape[:2], *burning.shape[2:])).copy()}


@pytest.fixture
def toys():
    """Register the two toy observations for one test, and leave the registry as it was."""
    before = dict(OBSERVATIONS)
    register_observation("toy_box", box_space, box_observe, description="features and the burning share", rescale=box_rescale)
    register_observation("toy_dict", dict_space, dict_observe, description="features and the burning map")
    yield
    OBSERVATIONS.clear()
    OBSERVATIONS.update(before)


# ------------------------------------------------------------------------------------ the registry
def test_the_paper_s_features_are_the_default_and_the_global_state_is_built_in():
    assert WildfireConfig().observation == "features" and list(OBSERVATIONS)[:2] == ["features", "global_state"]
    default, named = (
        WildfireVecEnv(n_envs=2, seed=3, **SMALL),
        WildfireVecEnv(n_envs=2, seed=3, observation="features", **SMALL),
    )
    assert default.observation_space == named.observation_space == features_space(default.config)
    assert np.array_equal(default.reset(), named.reset())
    actions = np.arange(default.num_envs) % 8
    assert np.array_equal(default.step(actions)[0], named.step(actions)[0])
    state = WildfireVecEnv(n_envs=2, seed=3, observation="global_state", **SMALL).observation_space
    assert isinstance(state, spaces.Dict) and state["obs"] == default.observation_space
    assert state["state"].shape == (len(observations.STATE_PLANES), 8, 8)


def test_an_unknown_observation_is_refused_naming_the_registered_ones():
    with pytest.raises(ValueError, match=r"`observation` must be one of the registered observations \['features', "):
        WildfireConfig(observation="pixels")
    with pytest.raises(ValueError, match="`observation`"):
        parallel_env(observation=3)


def test_registration_checks_its_arguments_and_refuses_a_second_entry_of_a_name(toys):
    with pytest.raises(ValueError, match="already registered"):
        register_observation("toy_box", box_space, box_observe)
    with pytest.raises(ValueError, match="`name` must be lower-case"):
        register_observation("Toy Box", box_space, box_observe)
    with pytest.raises(TypeError, match=r"`space` must be callable as space\(config\)"):
        register_observation("toy_other", "box", box_observe)
    with pytest.raises(TypeError, match=r"`observe` must be callable as observe\(sim, forests, features\)"):
        register_observation("toy_other", box_space, None)
    with pytest.raises(TypeError, match="`rescale` must be None or callable"):
        register_observation("toy_other", box_space, box_observe, rescale=2.0)
    assert "toy_other" not in OBSERVATIONS


def test_a_wrong_observation_is_refused_at_the_first_reset_naming_it(toys):
    register_observation("toy_wrong", box_space, lambda sim, forests, features: features.astype(np.float64))
    env = WildfireVecEnv(observation="toy_wrong", **SMALL)
    with pytest.raises(ValueError, match=r"observation 'toy_wrong': .* must return float32 arrays of shape \(1, 5, 16\)"):
        env.reset()
    register_observation("toy_space", lambda config: spaces.Discrete(3), box_observe)
    with pytest.raises(TypeError, match="a gymnasium Box or a Dict of Boxes"):
        WildfireVecEnv(observation="toy_space", **SMALL)


def test_an_env_keeps_the_observation_it_was_built_with(toys):
    config = WildfireConfig(observation="toy_box", **SMALL)
    register_observation("toy_box", dict_space, dict_observe, overwrite=True)
    assert config.observation_entry.space is box_space and config.replace(max_cycles=20).observation_entry.space is box_space
    assert WildfireConfig(observation="toy_box").observation_entry.space is dict_space  # a new config: the registry's
    assert pickle.loads(pickle.dumps(config)).observation_entry.observe is box_observe  # module-level functions pickle


# -------------------------------------------------------------------- one registration, every face
@pytest.mark.parametrize("name", ["toy_box", "toy_dict", "global_state"])
def test_every_face_offers_a_registered_observation(toys, name):
    kwargs = {**SMALL, "observation": name}
    expected = OBSERVATIONS[name].space(WildfireConfig(**kwargs))
    parallel = parallel_env(**kwargs)
    assert parallel.observation_space("drone_0") == expected
    parallel_api_test(parallel, num_cycles=30)
    api_test(aec_env(**kwargs), num_cycles=30)
    joint = WildfireJointEnv(**kwargs)
    check_env(joint, skip_render_check=True)
    vec = WildfireVecEnv(n_envs=2, seed=1, **kwargs)
    assert vec.observation_space == expected
    first = vec.reset()
    assert vec.observation_space.contains(observations.take(first, 0))
    # SuperSuit's pipeline: forest k is the PettingZoo env reset with seed + k
    supersuit = make_vec_env(n_envs=2, seed=1, wrappers=[], **kwargs)
    assert supersuit.observation_space == expected
    reference, _ = parallel_env(**kwargs).reset(seed=2)
    flat = supersuit.reset()
    for drone in range(5):
        mine, theirs = observations.take(flat, 5 + drone), reference[f"drone_{drone}"]
        if isinstance(mine, dict):
            assert all(np.array_equal(mine[key], theirs[key]) for key in theirs)
        else:
            assert np.array_equal(mine, theirs)


def test_a_registered_observation_reaches_torchrl_and_benchmarl(toys):
    pytest.importorskip("torchrl")
    from torchrl.envs.utils import check_env_specs

    from sb3_wildfire.envs.torchrl_env import WildfireTorchRLEnv

    for name in ("toy_box", "toy_dict"):
        check_env_specs(WildfireTorchRLEnv(n_forests=2, seed=0, observation=name, **SMALL))
        rollout = WildfireTorchRLEnv(n_forests=2, seed=0, observation=name, **SMALL).rollout(3)
        reference = WildfireVecEnv(n_envs=2, seed=0, observation=name, **SMALL).reset()
        observed = rollout["drone", "observation"][:, 0]
        if name == "toy_dict":
            for key in ("features", "burning"):
                assert np.array_equal(observed[key].numpy().reshape(10, *reference[key].shape[1:]), reference[key])
        else:
            assert observed.shape == (2, 5, 16) and np.array_equal(observed.numpy().reshape(10, 16), reference)
    pytest.importorskip("benchmarl")
    from sb3_wildfire.envs.benchmarl_task import WildfireTask

    task = WildfireTask.WILDFIRE.get_task({**SMALL, "n_drones": 2, "observation": "toy_box"})
    env = task.get_env_fun(num_envs=2, continuous_actions=False, seed=0, device="cpu")()
    assert task.observation_spec(env)["drone", "observation"].shape == (2, 16)


def test_a_mix_reads_the_observation_of_its_configs(toys):
    mix = MixedWildfireVecEnv(
        4, [{"grid_size": 8, "observation": "toy_box"}, {"grid_size": 12, "observation": "toy_box"}], seed=0
    )
    batch = mix.reset()
    assert batch.shape == (20, 16) and mix.observation_space.shape == (16,)
    own = observations.by_slot(mix.envs[0].sim.observations, 10)  # the grid of 8's, in its own units
    assert np.array_equal(batch[:10, :5], own[:, :5] * np.float32(1.5)) and np.array_equal(batch[:10, 5:], own[:, 5:])
    teams = MixedWildfireVecEnv(
        2, [{"n_drones": 2, "observation": "toy_dict", **SMALL}, {"n_drones": 3, "observation": "toy_dict", **SMALL}]
    )
    assert set(teams.reset()) == {"features", "burning"} and teams.reset()["burning"].shape == (5, 1, 8, 8)
    with pytest.raises(
        ValueError,
        match=r"must observe the same features: grid8_drones5 gives \{'burning': \(1, 8, 8\), 'features': \(15,\)\}",
    ):
        MixedWildfireVecEnv(2, [{"grid_size": 8, "observation": "toy_dict"}, {"grid_size": 12, "observation": "toy_dict"}])
    with pytest.raises(ValueError, match="must observe the same observation"):
        MixedWildfireVecEnv(2, [{"grid_size": 8}, {"grid_size": 12, "observation": "toy_box"}])


@pytest.mark.parametrize("name, buffer", [("toy_box", "ReplayBuffer"), ("toy_dict", "DictReplayBuffer")])
def test_a_registered_observation_trains_checkpoints_resumes_exactly_evaluates_and_renders(toys, tmp_path, name, buffer):
    env_kwargs = {**SMALL, "observation": name}
    settings = {
        "n_envs": 1,
        "env_kwargs": env_kwargs,
        "preset": "paper",
        "hyperparams": {"learning_starts": 20, "buffer_size": 1_000, "batch_size": 16, "train_freq": 4},
        "eval_freq": 0,
        "verbose": 0,
        "seed": 5,
    }
    model, run_dir, loaded = train_and_resume_exactly(tmp_path, "dqn", settings)  # the resume reads the buffer back
    assert type(model.replay_buffer).__name__ == buffer and model.observation_space == model.get_env().observation_space
    assert (run_dir / "checkpoints" / "replay_buffer_160_steps.npz").is_file()
    assert loaded.wildfire["env_kwargs"]["observation"] == name  # the record names it, so every road rebuilds it

    result = evaluate(loaded, 4, **SMALL)  # the observation comes from the model's record
    assert result.n_episodes == 4 and np.array_equal(result.scores, evaluate(model, 4, **env_kwargs).scores)
    frames, info = record_episode(loaded, seed=0, **SMALL)
    assert len(frames) == info["episode_length"] + 1 and frames[0].ndim == 3
    assert main(["evaluate", str(run_dir / "final_model.zip"), "--episodes", "2"]) == 0
    assert main(["render", str(run_dir / "final_model.zip"), "--output", str(tmp_path / "fire.gif")]) == 0
    assert dataclasses.asdict(WildfireConfig(**env_kwargs))["observation"] == name


@pytest.mark.parametrize("name", ["toy_box", "toy_dict"])
def test_the_tuned_preset_says_it_scales_the_paper_s_features_only(toys, tmp_path, name):
    with pytest.raises(ValueError, match="train another observation with preset='paper'"):
        train("dqn", total_timesteps=100, n_envs=1, env_kwargs={**SMALL, "observation": name}, output=tmp_path, verbose=0)
    assert not any(tmp_path.iterdir())  # nothing written
