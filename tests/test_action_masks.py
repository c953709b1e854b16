"""Action masks: the moves that keep a drone inside the grid, as sb3-contrib's MaskablePPO and PettingZoo read them."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
import torch
from sb3_contrib import MaskablePPO
from sb3_contrib.common.maskable.utils import get_action_masks, is_masking_supported
from stable_baselines3.common.vec_env import VecEnvWrapper, VecMonitor, VecNormalize

from sb3_wildfire import make_vec_env, parallel_env
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.drones import MOVES, N_ACTIONS, Drones
from sb3_wildfire.envs.gymnasium_env import WildfireJointEnv
from sb3_wildfire.envs.vec_env import WildfireVecEnv

pytestmark = pytest.mark.filterwarnings("ignore::UserWarning")
SMALL = {"grid_size": 8, "n_drones": 3, "max_cycles": 15}


def brute_force_masks(positions: np.ndarray, grid_size: int) -> np.ndarray:
    """Masks from the positions ``(..., 2)`` and MOVES, one cell and one move at a time."""
    flat = positions.reshape(-1, 2)
    masks = np.zeros((len(flat), N_ACTIONS), dtype=bool)
    for i, (row, col) in enumerate(flat.tolist()):
        for action, (d_row, d_col) in enumerate(MOVES.tolist()):
            masks[i, action] = 0 <= row + d_row < grid_size and 0 <= col + d_col < grid_size
    return masks.reshape(*positions.shape[:-1], N_ACTIONS)


def test_a_masked_move_is_one_the_step_would_clip():
    """One drone on every cell of the grid: a move is allowed exactly when the step moves the drone by MOVES."""
    size = 6
    drones = Drones(1, WildfireConfig(grid_size=size, n_drones=size * size))
    cells = np.stack(np.divmod(np.arange(size * size), size), axis=-1)[None]
    drones.place(cells)
    masks = drones.action_masks()
    assert masks.shape == (1, size * size, N_ACTIONS) and masks.dtype == np.bool_
    np.testing.assert_array_equal(masks, brute_force_masks(cells, size))
    for action in range(N_ACTIONS):
        drones.place(cells)
        drones.move(np.full((1, size * size), action))
        unclipped = np.all(drones.positions == cells + MOVES[action], axis=-1)
        np.testing.assert_array_equal(masks[..., action], unclipped)
    # 3 moves in a corner, 5 on an edge, 8 inside
    counts = masks[0].sum(axis=-1).reshape(size, size)
    assert counts[0, 0] == counts[0, -1] == counts[-1, 0] == counts[-1, -1] == 3
    assert set(counts[0, 1:-1].tolist()) == set(counts[1:-1, 0].tolist()) == {5}
    assert set(counts[1:-1, 1:-1].reshape(-1).tolist()) == {8}


def test_drones_pickled_without_the_mask_table_get_it_back():
    drones = Drones(2, WildfireConfig(grid_size=8, n_drones=3))
    drones.reset(np.random.default_rng(0))
    state = dict(drones.__dict__)
    del state["_move_inside_table"]
    restored = Drones.__new__(Drones)
    restored.__setstate__(pickle.loads(pickle.dumps(state)))
    np.testing.assert_array_equal(restored.action_masks(), drones.action_masks())


def _pettingzoo_masks(seed: int, actions: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Play the PettingZoo env: the info masks after each reset and step, and the last-step ones checked."""
    env = parallel_env(**SMALL)
    _, infos = env.reset(seed=seed)
    masks, last_masks = [], []
    for step_actions in actions:
        info_masks = np.stack([infos[agent]["action_mask"] for agent in env.possible_agents])
        assert info_masks.dtype == np.int8 and info_masks.shape == (SMALL["n_drones"], N_ACTIONS)
        np.testing.assert_array_equal(info_masks, brute_force_masks(env.drone_positions, SMALL["grid_size"]))
        np.testing.assert_array_equal(info_masks, env.action_masks())
        masks.append(info_masks.astype(bool))
        *_, infos = env.step(dict(zip(env.agents, step_actions.tolist(), strict=True)))
        if not env.agents:  # the last step of the fire carries the masks of its final cells
            last = np.stack([infos[agent]["action_mask"] for agent in env.possible_agents])
            np.testing.assert_array_equal(last, brute_force_masks(env.drone_positions, SMALL["grid_size"]))
            last_masks.append(last)
            _, infos = env.reset()
    return masks, last_masks


def _vec_env_masks(venv, actions: np.ndarray) -> tuple[list[np.ndarray], int]:
    """Step ``venv`` with ``actions`` (steps, forests, drones): its masks before each step, and the fires ended."""
    venv.reset()
    masks, ended = [], 0
    for step_actions in actions:
        mask = venv.action_masks()
        assert mask.shape == (venv.num_envs, N_ACTIONS) and mask.dtype == np.bool_
        np.testing.assert_array_equal(get_action_masks(venv), mask)
        masks.append(mask)
        _, _, dones, infos = venv.step(step_actions.reshape(-1))
        ended += int(dones.sum())
        assert all("action_mask" not in info for info in infos)
    return masks, ended


def test_both_backends_and_the_pettingzoo_env_agree_on_random_fires():
    """Before every step, fires' ends and auto-resets included, the masks are the brute-force ones of the drones' cells."""
    actions = np.random.default_rng(0).integers(N_ACTIONS, size=(60, 2, SMALL["n_drones"]))
    n_drones = SMALL["n_drones"]
    batched = WildfireVecEnv(n_envs=1, seed=7, **SMALL)
    batched_masks, ended = _vec_env_masks(batched, actions[:, :1])
    assert ended >= 3 * n_drones  # several auto-resets
    supersuit = make_vec_env(n_envs=2, seed=7, wrappers=[], **SMALL)
    supersuit_masks, _ = _vec_env_masks(supersuit, actions)
    assert supersuit.reset_infos and all("action_mask" not in info for info in supersuit.reset_infos)
    for forest in (0, 1):  # SuperSuit's forest k is the PettingZoo env reset with seed + k
        pz_masks, last_masks = _pettingzoo_masks(7 + forest, actions[:, forest])
        assert len(last_masks) >= 3
        slots = slice(forest * n_drones, (forest + 1) * n_drones)
        np.testing.assert_array_equal(np.stack(supersuit_masks)[:, slots], np.stack(pz_masks))
        if forest == 0:  # the batched backend with n_envs=1 is the PettingZoo env with the same seed
            np.testing.assert_array_equal(np.stack(batched_masks), np.stack(pz_masks))
    # the drones start on the border, so some moves are masked
    assert not np.stack(batched_masks).all()


def test_masks_do_not_change_the_episodes():
    """Asking for the masks at every step leaves observations and rewards as they are."""
    actions = np.random.default_rng(1).integers(N_ACTIONS, size=(40, 6))
    runs = []
    for ask in (False, True):
        venv = WildfireVecEnv(n_envs=2, seed=3, **SMALL)
        observations = [venv.reset()]
        rewards = []
        for step_actions in actions:
            if ask:
                venv.action_masks()
            obs, reward, _, _ = venv.step(step_actions)
            observations.append(obs)
            rewards.append(reward)
        runs.append((np.stack(observations), np.stack(rewards)))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


@pytest.mark.parametrize("backend", ["batched", "supersuit"])
def test_sb3_contrib_reads_the_masks_through_vec_env_wrappers(backend):
    wrappers = None if backend == "batched" else []
    venv = make_vec_env(n_envs=2, seed=0, wrappers=wrappers, **SMALL)
    venv.reset()
    expected = venv.action_masks()
    for env in (venv, VecNormalize(venv), VecMonitor(venv), VecNormalize(VecMonitor(venv))):
        assert is_masking_supported(env)
        masks = get_action_masks(env)
        assert masks.shape == (6, N_ACTIONS) and masks.dtype == np.bool_
        np.testing.assert_array_equal(masks, expected)
    # one row per requested slot
    rows = venv.env_method("action_masks", indices=[4, 1])
    assert len(rows) == 2
    np.testing.assert_array_equal(np.stack(rows), expected[[4, 1]])
    np.testing.assert_array_equal(np.stack(venv.env_method("action_masks", indices=5)), expected[[5]])
    with pytest.raises(IndexError, match="slot indices"):
        venv.env_method("action_masks", indices=[6])
    # other methods: called once per requested slot, as before
    assert venv.env_method("env_is_wrapped", VecMonitor, indices=[0, 2]) == [[False] * 6, [False] * 6]


class _CheckMasks(VecEnvWrapper):
    """Record, for every action given, whether the env's mask allowed it."""

    def __init__(self, venv) -> None:
        super().__init__(venv)
        self.allowed: list[np.ndarray] = []
        self.masked_offered = 0

    def reset(self):
        return self.venv.reset()

    def step_async(self, actions: np.ndarray) -> None:
        masks = self.venv.action_masks()
        self.masked_offered += int((~masks).sum())
        self.allowed.append(masks[np.arange(len(actions)), actions])
        self.venv.step_async(actions)

    def step_wait(self):
        return self.venv.step_wait()


def test_maskable_ppo_learns_and_never_takes_a_masked_move():
    torch.set_num_threads(1)
    env = _CheckMasks(WildfireVecEnv(n_envs=1, grid_size=8, seed=0))
    model = MaskablePPO("MlpPolicy", env, n_steps=16, batch_size=40, seed=0, device="cpu")
    model.learn(200)
    assert model.num_timesteps >= 200
    allowed = np.concatenate(env.allowed)
    assert len(allowed) >= 200 and allowed.all()
    assert env.masked_offered > 0  # there were masked moves to avoid
    # without the masks, a policy takes masked moves: the check above can fail
    unmasked = _CheckMasks(WildfireVecEnv(n_envs=1, grid_size=8, seed=0))
    unmasked.reset()
    for _ in range(40):
        unmasked.step(np.zeros(unmasked.num_envs, dtype=np.int64))  # always up: off the grid at the top row
    assert not np.concatenate(unmasked.allowed).all()


def test_the_joint_env_masks_are_the_pettingzoo_ones():
    joint, par = WildfireJointEnv(**SMALL), parallel_env(**SMALL)
    joint.reset(seed=5)
    _, infos = par.reset(seed=5)
    rng = np.random.default_rng(5)
    for _ in range(10):
        masks = joint.action_masks()
        assert masks.shape == (SMALL["n_drones"], N_ACTIONS) and masks.dtype == np.bool_
        np.testing.assert_array_equal(masks, np.stack([infos[agent]["action_mask"] for agent in par.possible_agents]))
        action = rng.integers(N_ACTIONS, size=SMALL["n_drones"])
        _, _, terminated, truncated, _ = joint.step(action)
        *_, infos = par.step(dict(zip(par.agents, action.tolist(), strict=True)))
        if terminated or truncated:
            break


def test_the_aec_env_carries_the_parallel_env_masks():
    from sb3_wildfire import env as aec_env

    aec, par = aec_env(**SMALL), parallel_env(**SMALL)
    aec.reset(seed=2)
    _, infos = par.reset(seed=2)
    for _ in range(3 * SMALL["n_drones"]):  # three rounds of every drone acting
        agent = aec.agent_selection
        *_, info = aec.last()
        np.testing.assert_array_equal(info["action_mask"], infos[agent]["action_mask"])
        aec.step(2)  # left: masked for the drones on the left border, clipped there as before
        if agent == par.possible_agents[-1]:
            *_, infos = par.step(dict.fromkeys(par.agents, 2))
