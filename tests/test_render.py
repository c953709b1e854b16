"""Rendered fires: frames of large grids are downscaled, and videos are written from frames as they come."""

from __future__ import annotations

import numpy as np
import pytest

from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.forest import BURNED, BURNING, HEALTHY
from sb3_wildfire.envs.render import MAX_PANEL_PIXELS, check_fps, rgb_frame, save_video


def _maps(size):
    rng = np.random.default_rng(0)
    cells = np.full((size, size), HEALTHY, dtype=np.int8)
    cells[size // 2, size // 2] = BURNING  # one burning cell must still show
    cells[:4, :] = BURNED
    return cells, rng.random((size, size)), rng.random((size, size)) * 50.0, np.array([[1, 2], [size - 1, size - 1]])


@pytest.mark.parametrize("size", [500, 1024])
def test_frames_of_large_grids_are_downscaled_to_a_bounded_size(size):
    cells, density, temperature, positions = _maps(size)
    frame = rgb_frame(cells, density, temperature, positions, 100.0)
    assert frame.shape[0] <= MAX_PANEL_PIXELS and frame.shape[1] <= 2 * MAX_PANEL_PIXELS + MAX_PANEL_PIXELS // 8
    assert (frame == [255, 96, 0]).all(axis=-1).any()  # the lone burning cell is still drawn (as its block)


def test_frames_of_small_grids_keep_their_scale():
    cells, density, temperature, positions = _maps(192)  # 4 pixels a cell: 768 pixels, the largest undivided panel
    assert rgb_frame(cells, density, temperature, positions, 100.0).shape == (768, 2 * 768 + 2, 3)


def test_the_env_renders_a_large_grid_in_bounded_frames():
    from sb3_wildfire import parallel_env

    env = parallel_env(grid_size=400, n_drones=2, render_mode="rgb_array")
    env.reset(seed=0)
    frame = env.render()
    assert frame.shape[0] <= MAX_PANEL_PIXELS and frame.nbytes < 2_000_000


@pytest.mark.parametrize("suffix", [".gif", ".mp4"])
def test_videos_are_written_from_a_generator_of_frames(tmp_path, suffix):
    if suffix == ".mp4":
        pytest.importorskip("imageio_ffmpeg")
    sent = []

    def frames():
        for index in range(5):
            sent.append(index)
            yield np.full((20, 30, 3), 40 * index, dtype=np.uint8)

    path = tmp_path / f"fire{suffix}"
    save_video(frames(), path, fps=5.0)
    assert sent == [0, 1, 2, 3, 4] and path.stat().st_size > 0
    with pytest.raises(ValueError, match="`frames` is empty"):
        save_video(iter(()), tmp_path / f"empty{suffix}")
    assert not (tmp_path / f"empty{suffix}").exists() and [p.name for p in tmp_path.iterdir()] == [path.name]


@pytest.mark.parametrize("fps", [0.001, 0.0, 1000.0, float("nan")])
def test_frame_rates_a_video_cannot_hold_are_refused(fps, tmp_path):
    with pytest.raises(ValueError, match=r"`fps` must be a finite float in \[0.01, 100.0\]"):
        check_fps(fps)
    with pytest.raises(ValueError, match="`fps`"):
        save_video([np.zeros((4, 4, 3), dtype=np.uint8)], tmp_path / "f.gif", fps=fps)
    assert not list(tmp_path.iterdir())


def test_max_cycles_is_bounded():
    from sb3_wildfire.envs.config import MAX_CYCLES

    assert WildfireConfig(max_cycles=MAX_CYCLES).max_cycles == MAX_CYCLES
    with pytest.raises(ValueError, match=rf"`max_cycles` must be in \[1, {MAX_CYCLES}\]"):
        WildfireConfig(max_cycles=MAX_CYCLES + 1)
