"""Every bad keyword gets a clear error naming the argument, the value and what is allowed."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from sb3_wildfire import parallel_env

BAD = [
    ("grid_size", 4, ValueError, r"`grid_size` must be in \[5, 1024\], got 4"),
    ("grid_size", 32.0, TypeError, r"`grid_size` must be an int, got 32.0"),
    ("grid_size", True, TypeError, r"`grid_size` must be an int"),
    ("n_drones", 0, ValueError, r"`n_drones` must be >= 1, got 0"),
    ("n_drones", -3, ValueError, r"`n_drones` must be in \[0, 1024\], got -3"),
    ("n_drones", "5", TypeError, r"`n_drones` must be an int, got '5'"),
    ("ignition_rate", 1.5, ValueError, r"`ignition_rate` must be a finite float in \[0.0, 1.0\], got 1.5"),
    ("ignition_rate", float("nan"), ValueError, r"`ignition_rate` must be a finite float"),
    ("ignition_rate", None, TypeError, r"`ignition_rate` must be a float, got None"),
    ("burnout_rate", -0.1, ValueError, r"`burnout_rate` must be a finite float in \[0.0, 1.0\], got -0.1"),
    ("density_sigma", -1.0, ValueError, r"`density_sigma` must be a finite float >= 0.0, got -1.0"),
    ("density_sigma", float("inf"), ValueError, r"`density_sigma` must be a finite float"),
    ("min_ignition_density", 0.95, ValueError, r"`min_ignition_density` must be a finite float in \[0.0, 0.9\]"),
    ("temperature_sigma", -0.5, ValueError, r"`temperature_sigma` must be a finite float >= 0.0, got -0.5"),
    ("cooling", 1.2, ValueError, r"`cooling` must be a finite float in \[0.0, 1.0\], got 1.2"),
    ("max_temperature", 0.0, ValueError, r"`max_temperature` must be a finite float > 0.0, got 0.0"),
    ("max_temperature", 1e39, ValueError, r"`max_temperature` must be <= 1e\+30 \(the temperature field is float32"),
    ("density_sigma", 1e7, ValueError, r"`density_sigma` must be <= 2 \* grid_size = 64 \(a wider Gaussian barely varies"),
    ("temperature_sigma", 65.0, ValueError, r"`temperature_sigma` must be <= 2 \* grid_size = 64"),
    ("retardant_threshold", -1.0, ValueError, r"`retardant_threshold` must be a finite float >= 0.0"),
    ("help_feature", 1, TypeError, r"`help_feature` must be a bool, got 1"),
    ("log_temperature", "yes", TypeError, r"`log_temperature` must be a bool, got 'yes'"),
    ("max_cycles", 0, ValueError, r"`max_cycles` must be in \[1, 10000\], got 0"),
    ("max_cycles", 10**18, ValueError, r"`max_cycles` must be in \[1, 10000\], got 1000000000000000000"),
    ("max_cycles", 10.5, TypeError, r"`max_cycles` must be an int, got 10.5"),
    ("cell_size", 1e-300, ValueError, r"`cell_size` must be a finite float in \[1.0, 10000.0\], got 1e-300"),
    ("cell_size", 0.5, ValueError, r"`cell_size` must be a finite float in \[1.0, 10000.0\], got 0.5"),
    ("render_mode", "rgb", ValueError, r"`render_mode` must be one of \[None, 'human', 'rgb_array', 'ansi'\], got 'rgb'"),
]


@pytest.mark.parametrize("name, value, error, message", BAD, ids=[f"{b[0]}={b[1]!r}" for b in BAD])
def test_bad_keyword(name, value, error, message):
    with pytest.raises(error, match=message):
        parallel_env(**{name: value})


def test_bad_keyword_allocates_nothing(monkeypatch):
    import sb3_wildfire.envs.pettingzoo_env as module

    def fail(*args, **kwargs):
        raise AssertionError("the simulator was built before validation")

    monkeypatch.setattr(module, "WildfireSimulator", fail)
    with pytest.raises(ValueError, match="grid_size"):
        parallel_env(grid_size=2)


def test_unknown_keyword():
    with pytest.raises(TypeError, match="n_agents"):
        parallel_env(n_agents=3)


def test_numpy_scalars_are_accepted():
    env = parallel_env(grid_size=np.int64(12), ignition_rate=np.float32(0.2))
    assert env.config.grid_size == 12 and isinstance(env.config.grid_size, int)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"max_cycles": 20}, "below 50"),
        ({"retardant_threshold": 99.0}, "can never drop retardant"),
        ({"burnout_rate": 0.0}, "never burn out"),
        ({"min_ignition_density": 0.8}, "few vegetation maps"),
    ],
)
def test_odd_values_warn(kwargs, message):
    with pytest.warns(UserWarning, match=message):
        parallel_env(**kwargs)


def test_defaults_do_not_warn():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        parallel_env()


def test_max_cycles_setter_validates():
    env = parallel_env()
    env.max_cycles = 200
    assert env.max_cycles == 200
    with pytest.raises(ValueError, match="max_cycles"):
        env.max_cycles = 0


# ------------------------------------------------ one helper, one convention, every public function
def _public_calls():
    import sb3_wildfire
    from sb3_wildfire.algos.presets import tuned_dqn_kwargs
    from sb3_wildfire.evaluation import evaluate
    from sb3_wildfire.evaluation.baselines import RandomPolicy, evaluate_baseline
    from sb3_wildfire.experiments import jobs_for, run_jobs
    from sb3_wildfire.runs.train import train

    def tmp_train(**kwargs):  # arguments are checked before any folder is made, so nothing is written
        return train(output="/nonexistent/never-written", **kwargs)

    policy = RandomPolicy(0)
    return [
        ("n_envs", lambda v: sb3_wildfire.make_vec_env(n_envs=v)),
        ("seed", lambda v: sb3_wildfire.make_vec_env(seed=v)),
        ("grid_size", lambda v: sb3_wildfire.parallel_env(grid_size=v)),
        ("n_envs", lambda v: tmp_train(n_envs=v)),
        ("total_timesteps", lambda v: tmp_train(total_timesteps=v)),
        ("eval_episodes", lambda v: tmp_train(eval_episodes=v)),
        ("seed", lambda v: tmp_train(seed=v)),
        ("n_episodes", lambda v: evaluate(policy, v)),
        ("n_episodes", lambda v: evaluate_baseline("random", v)),
        ("max_parallel", lambda v: evaluate_baseline("random", 2, max_parallel=v)),
        ("total_timesteps", lambda v: tuned_dqn_kwargs(v)),
        ("timesteps", lambda v: jobs_for("ablation", timesteps=v)),
        ("workers", lambda v: run_jobs([], "/nonexistent", workers=v)),
    ]


@pytest.mark.parametrize("index", range(13))
def test_every_public_function_raises_type_error_for_types_and_value_error_for_values(index):
    name, call = _public_calls()[index]
    with pytest.raises(TypeError, match=rf"`{name}` must be an int, got 1.5 of type float"):
        call(1.5)
    with pytest.raises(TypeError, match=rf"`{name}` must be an int, got True of type bool"):
        call(True)
    with pytest.raises(ValueError, match=rf"`{name}` must be"):
        call(-1)


def test_seeds_are_bounded_by_what_numpy_and_sb3_store():
    import sb3_wildfire

    with pytest.raises(ValueError, match=r"`seed` must be in \[0, 4294967295\], got 4294967296"):
        sb3_wildfire.make_vec_env(seed=2**32)


def test_the_largest_max_temperature_keeps_observations_finite():
    env = parallel_env(grid_size=8, max_temperature=1e30, retardant_threshold=1.0)
    observations, _ = env.reset(seed=0)
    for _ in range(30):
        if not env.agents:
            break
        observations, *_ = env.step({agent: 0 for agent in env.agents})
        assert all(np.isfinite(obs).all() for obs in observations.values())
    assert np.isfinite(env.unwrapped.temperature).all()


def test_the_smallest_cell_size_keeps_terrain_observations_and_bounds_finite():
    from sb3_wildfire.envs.config import CELL_SIZE_RANGE, MAX_RELIEF

    env = parallel_env(grid_size=16, n_drones=2, terrain_relief=MAX_RELIEF, terrain_sigma=1.0, cell_size=CELL_SIZE_RANGE[0])
    space = env.observation_space("drone_0")
    assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
    observations, _ = env.reset(seed=0)
    for _ in range(5):
        assert all(np.isfinite(obs).all() and space.contains(obs) for obs in observations.values())
        observations, *_ = env.step({agent: 0 for agent in env.agents})


def test_thread_counts_are_bounded(tmp_path):
    from sb3_wildfire.common.validation import MAX_THREADS, check_threads
    from sb3_wildfire.runs.train import train

    assert check_threads("threads", MAX_THREADS) == MAX_THREADS
    for bad in (0, MAX_THREADS + 1, 20_000, 100_000):
        with pytest.raises(ValueError, match=rf"`threads` must be in \[1, {MAX_THREADS}\], got {bad}"):
            train(total_timesteps=1, threads=bad, output=tmp_path / "runs")
    assert not (tmp_path / "runs").exists()
