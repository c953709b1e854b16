"""TorchRL (and BenchMARL, built on it) reads the PettingZoo env through its own PettingZooWrapper."""

from __future__ import annotations

import numpy as np
import pytest

import sb3_wildfire
from sb3_wildfire.envs.simulator import FINAL_INFO_KEYS, REWARD_INFO_KEYS

pytestmark = pytest.mark.filterwarnings("ignore")
torchrl_pettingzoo = pytest.importorskip("torchrl.envs.libs.pettingzoo")
KEYS = {*REWARD_INFO_KEYS, *FINAL_INFO_KEYS}
INFO_KEYS = {*KEYS, "action_mask"}  # TorchRL's use_mask=True takes the mask out of the info into "action_mask"


def test_every_info_has_the_same_keys_from_reset_on():
    env = sb3_wildfire.parallel_env(grid_size=12, n_drones=3, max_cycles=30)
    _, infos = env.reset(seed=0)
    assert all(set(info) == INFO_KEYS for info in infos.values())
    assert infos["drone_0"]["episode_length"] == 0 and infos["drone_0"]["reward_clean"] == 0.0
    assert infos["drone_0"]["score"] == pytest.approx(1 - 9 / 144)  # the 3x3 start fire counts as burned
    rng = np.random.default_rng(0)
    steps = 0
    while env.agents:
        actions = {agent: int(rng.integers(8)) for agent in env.agents}
        *_, infos = env.step(actions)
        steps += 1
        info = infos["drone_0"]
        assert set(info) == INFO_KEYS and info["episode_length"] == steps
        assert info["burned_fraction"] == pytest.approx(1 - info["score"])
        cells = env.unwrapped.cells
        assert info["score"] == pytest.approx(np.count_nonzero(cells == 0) / cells.size)


def test_torchrl_wrapper_checks_its_specs_and_a_rollout_reads_the_score():
    from torchrl.envs.utils import check_env_specs

    env = torchrl_pettingzoo.PettingZooWrapper(
        sb3_wildfire.parallel_env(grid_size=12, n_drones=3, max_cycles=30), use_mask=True, categorical_actions=True, seed=0
    )
    check_env_specs(env)
    info_keys = set(env.full_observation_spec["drone", "info"].keys())
    assert info_keys == KEYS
    rollout = env.rollout(100, break_when_any_done=True)
    done = rollout["next", "done"].squeeze(-1)
    assert bool(done[-1]) and not bool(done[:-1].any())
    last = rollout["next", "drone", "info"][-1]
    score = float(last["score"][0])
    assert 0.0 <= score <= 1.0
    assert float(last["burned_fraction"][0]) == pytest.approx(1.0 - score)
    assert int(last["episode_length"][0]) == len(rollout)
    lengths = rollout["next", "drone", "info", "episode_length"][:, 0].squeeze(-1).tolist()
    assert lengths == list(range(1, len(rollout) + 1))
    # the info's action_mask is TorchRL's mask: its random actions keep to the grid
    masks, actions = rollout["drone", "action_mask"], rollout["drone", "action"]
    assert masks.shape == (len(rollout), 3, 8) and not bool(masks.all())
    assert bool(masks.gather(-1, actions.unsqueeze(-1)).all())
