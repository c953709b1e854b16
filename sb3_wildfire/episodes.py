"""Play one rendered fire with a policy (for GIFs and TensorBoard images)."""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_wildfire.common.validation import check_int, check_seed
from sb3_wildfire.envs.pettingzoo_env import WildfireParallelEnv
from sb3_wildfire.envs.render import overlay

__all__ = ["record_episode"]


def record_episode(
    model: Any,
    *,
    seed: int | None = None,
    deterministic: bool = True,
    max_frames: int | None = None,
    annotate: bool = False,
    **env_kwargs: Any,
) -> tuple[list[np.ndarray], dict[str, Any]]:
    """Play one fire on the PettingZoo env with ``model.predict`` acting for every drone.

    Returns the ``rgb_array`` frames (the first one before any move) and the last step's info of
    ``drone_0`` (``score``, ``episode_length``, ...). ``max_frames`` keeps evenly spaced frames only.
    ``annotate=True`` puts each frame under a strip with its step and the score so far
    (:func:`~sb3_wildfire.envs.render.overlay`).
    """
    if max_frames is not None:
        check_int("max_frames", max_frames, 1)
    check_seed("seed", seed)
    env = WildfireParallelEnv(render_mode="rgb_array", **env_kwargs)
    observations, info = env.reset(seed=seed)
    info = info["drone_0"]

    def frame() -> np.ndarray:
        picture = env._frame()
        if not annotate:
            return picture
        text = f"step {info['episode_length']}   score {info['score']:.3f}"
        if not env.agents and info["episode_length"]:
            text += " (final)"
        return overlay(picture, text)

    frames: list[np.ndarray] = [frame()]
    while env.agents:
        batch = np.stack([observations[agent] for agent in env.agents])
        actions, _ = model.predict(batch, deterministic=deterministic)
        observations, _, _, _, infos = env.step(dict(zip(env.agents, np.asarray(actions).reshape(-1).tolist(), strict=True)))
        info = infos["drone_0"]
        frames.append(frame())
    if max_frames is not None and len(frames) > max_frames:
        keep = np.linspace(0, len(frames) - 1, max_frames).round().astype(int)
        frames = [frames[i] for i in keep]
    return frames, info
