"""PettingZoo's own test suite on the wildfire env, over a table of keyword sets."""

from __future__ import annotations

import pickle
import warnings

import numpy as np
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, parallel_seed_test, render_test
from pettingzoo.utils.conversions import aec_to_parallel

import sb3_wildfire
from sb3_wildfire import env, parallel_env

KWARG_SETS = [
    {},
    {"grid_size": 12},
    {"n_drones": 1},
    {"n_drones": 8},
    {"help_feature": False, "log_temperature": False},
    {"grid_size": 10, "max_cycles": 7},
]
IDS = ["defaults", "small-grid", "one-drone", "eight-drones", "no-help-no-log", "tiny-max-cycles"]

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")


@pytest.mark.parametrize("kwargs", KWARG_SETS, ids=IDS)
def test_parallel_api(kwargs):
    parallel_api_test(parallel_env(**kwargs), num_cycles=kwargs.get("max_cycles", 1000))


@pytest.mark.parametrize("kwargs", KWARG_SETS, ids=IDS)
def test_parallel_seed(kwargs):
    parallel_seed_test(lambda: parallel_env(**kwargs), num_cycles=200)


@pytest.mark.parametrize("kwargs", KWARG_SETS, ids=IDS)
def test_aec_api(kwargs):
    api_test(env(**kwargs), num_cycles=300)


@pytest.mark.parametrize("kwargs", KWARG_SETS, ids=IDS)
def test_render(kwargs):
    render_test(lambda render_mode=None: env(render_mode=render_mode, **kwargs))


def test_max_cycles():
    max_cycles_test(sb3_wildfire)


@pytest.mark.parametrize("kwargs", KWARG_SETS, ids=IDS)
def test_pickle_round_trip(kwargs):
    par = parallel_env(**kwargs)
    par.reset(seed=3)
    for _ in range(5):
        par.step({agent: 1 for agent in par.agents})
    copy = pickle.loads(pickle.dumps(par))
    np.testing.assert_array_equal(copy.cells, par.cells)
    np.testing.assert_array_equal(copy.temperature, par.temperature)
    np.testing.assert_array_equal(copy.drone_positions, par.drone_positions)
    # the copy carries the generator too: both go on identically
    for _ in range(30):
        if not par.agents:
            break
        actions = {agent: 7 for agent in par.agents}
        out_a, out_b = par.step(actions), copy.step(actions)
        for a, b in zip(out_a, out_b, strict=True):
            assert pickle.dumps(a) == pickle.dumps(b)


def test_registered_in_pettingzoo():
    import pettingzoo

    par = pettingzoo.make("parallel", "sb3_wildfire/wildfire-v0", grid_size=8)
    assert par.metadata["name"] == "wildfire_v0"
    assert par.unwrapped.config.grid_size == 8
    aec = pettingzoo.make("aec", "sb3_wildfire/wildfire-v0")
    aec.reset(seed=0)
    assert aec.agent_selection == "drone_0"


def test_round_trip_through_aec_and_back():
    par = aec_to_parallel(env())
    observations, _ = par.reset(seed=0)
    assert set(observations) == {f"drone_{i}" for i in range(5)}


def test_metadata_and_spaces():
    par = parallel_env()
    assert par.metadata["name"] == "wildfire_v0"
    assert {"rgb_array", "ansi"} <= set(par.metadata["render_modes"])
    assert par.possible_agents == [f"drone_{i}" for i in range(5)]
    space = par.observation_space("drone_0")
    assert space.shape == (15,) and space.dtype == np.float32
    assert par.action_space("drone_3").n == 8
    assert par.state_space.shape == (3, 32, 32)
    par.reset(seed=0)
    assert par.state_space.contains(par.state())


def test_render_frames_show_the_model():
    par = parallel_env(grid_size=16, render_mode="rgb_array")
    par.reset(seed=0)
    frame = par.render()
    scale = 384 // 16
    assert frame.dtype == np.uint8 and frame.shape[0] == 16 * scale and frame.shape[2] == 3
    # the burning start fire is orange in the left panel, drones are blue somewhere
    row, col = 8, 8
    np.testing.assert_array_equal(frame[row * scale, col * scale], [255, 96, 0])
    assert np.any(np.all(frame == [30, 144, 255], axis=-1))
    text = parallel_env(grid_size=8, render_mode="ansi")
    text.reset(seed=0)
    lines = text.render().splitlines()
    assert lines[0].startswith("step 0: 9 burning")
    assert len(lines) == 9 and all(len(line) == 8 for line in lines[1:])


def test_render_without_mode_warns_and_returns_none():
    par = parallel_env()
    par.reset(seed=0)
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        assert par.render() is None


def test_step_after_end_and_bad_actions():
    par = parallel_env(grid_size=8, max_cycles=60)
    par.reset(seed=1)
    with pytest.raises(ValueError, match="no action for"):
        par.step({"drone_0": 0})
    with pytest.raises(ValueError, match=r"must be an integer action in \[0, 7\], got 9"):
        par.step({agent: 9 for agent in par.agents})
    while par.agents:
        par.step({agent: 0 for agent in par.agents})
    with pytest.raises(RuntimeError, match="call reset"):
        par.step({})


@pytest.mark.parametrize(
    "action, error, message",
    [
        (-0.5, TypeError, "got -0.5 of type float"),
        (1.0, TypeError, "got 1.0 of type float"),
        ("1", TypeError, "got '1' of type str"),
        (True, TypeError, "got True of type bool"),
        (np.float32(2), TypeError, "of type float32"),
        (np.array([1.5]), TypeError, "of type ndarray"),
        (8, ValueError, r"must be an integer action in \[0, 7\], got 8"),
        (np.int64(-1), ValueError, "got -1"),
    ],
)
def test_actions_are_integers_only(action, error, message):
    env = parallel_env(grid_size=8, n_drones=2)
    env.reset(seed=0)
    with pytest.raises(error, match=r"`actions\['drone_1'\]` must be an integer action"):
        env.step({"drone_0": 0, "drone_1": action})
    with pytest.raises(error, match=message):
        env.step({"drone_0": 0, "drone_1": action})


def test_integer_actions_of_every_documented_form_are_accepted():
    env = parallel_env(grid_size=8, n_drones=4)
    env.reset(seed=0)
    env.step({"drone_0": 1, "drone_1": np.int64(2), "drone_2": np.array([3]), "drone_3": np.array(4, dtype=np.int8)})


def test_actions_for_unknown_agents_are_refused():
    env = parallel_env(grid_size=8, n_drones=2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"names agents that are not live: \['drone_7'\]"):
        env.step({"drone_0": 0, "drone_1": 0, "drone_7": 0})


def test_montage_leaves_gaps_and_the_key_and_overlay_fit_any_width():
    from sb3_wildfire.envs.render import legend, montage, overlay

    frames = [np.full((10, 20, 3), value, dtype=np.uint8) for value in (0, 50, 100)]
    tiles = montage(frames, columns=2, gap=4)
    assert tiles.shape == (2 * 10 + 4, 2 * 20 + 4, 3)
    assert (tiles[:10, 20:24] == 255).all() and (tiles[10:14] == 255).all()  # white gaps between tiles
    assert (tiles[14:, 24:] == 255).all()  # the missing fourth tile is blank
    assert (tiles[14:24, :20] == 100).all()
    for width in (30, 200, 800):
        assert legend(width).shape[1:] == (width, 3)
        assert overlay(frames[0], "step 3").shape == (10 + 16, 20, 3)


@pytest.mark.parametrize("action", [1.5, True, 8, -1, None, "2"])
def test_the_aec_face_refuses_a_bad_action_when_it_is_given(action):
    aec = env(grid_size=8, n_drones=3)
    aec.reset(seed=0)
    aec.step(1)  # drone_0 acts
    with pytest.raises((TypeError, ValueError), match=r"`action of 'drone_1'` must be an integer action in \[0, 7\]"):
        aec.step(action)
    assert aec.agent_selection == "drone_1"  # nothing was taken: drone_1 may still act, and the cycle ends
    aec.step(2)
    aec.step(3)
    assert aec.agent_selection == "drone_0"


@pytest.mark.parametrize("actions", [[1, 2], (1, 2), np.array([1, 2]), 3])
def test_parallel_step_wants_a_dict_of_actions(actions):
    parallel = parallel_env(grid_size=8, n_drones=2)
    parallel.reset(seed=0)
    with pytest.raises(TypeError, match=r"`actions` must be a dict of one action per live agent \(\['drone_0', 'drone_1'\]\)"):
        parallel.step(actions)


@pytest.mark.parametrize("seed, error", [(2**32, ValueError), (2**64, ValueError), (-1, ValueError), (True, TypeError)])
def test_every_face_refuses_the_seeds_the_vector_env_refuses(seed, error):
    from sb3_wildfire.envs.gymnasium_env import WildfireJointEnv
    from sb3_wildfire.envs.vec_env import WildfireVecEnv

    with pytest.raises(error, match="`seed` must be"):
        WildfireVecEnv(n_envs=1, grid_size=8, n_drones=2).seed(seed)
    for face in (
        parallel_env(grid_size=8, n_drones=2),
        WildfireJointEnv(grid_size=8, n_drones=2),
        env(grid_size=8, n_drones=2),
    ):
        with pytest.raises(error, match="`seed` must be"):
            face.reset(seed=seed)
    assert parallel_env(grid_size=8, n_drones=2).reset(seed=2**32 - 1)  # the largest seed is fine
