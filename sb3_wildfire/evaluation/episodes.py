"""Play one rendered fire with a policy (for GIFs and TensorBoard images)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np

from sb3_wildfire.algos import with_model_observation
from sb3_wildfire.common.validation import check_int, check_seed
from sb3_wildfire.envs.pettingzoo_env import WildfireParallelEnv
from sb3_wildfire.envs.render import overlay
from sb3_wildfire.evaluation import scaled_for, takes_action_masks

__all__ = ["play_episode", "record_episode"]


def play_episode(
    model: Any,
    *,
    seed: int | None = None,
    deterministic: bool = True,
    annotate: bool = False,
    **env_kwargs: Any,
) -> Iterator[tuple[np.ndarray, dict[str, Any]]]:
    """Play one fire on the PettingZoo env with ``model.predict`` acting for every drone, a frame at a time.

    A recurrent policy carries its state through the fire; a masked one (MaskablePPO) gets each drone's
    ``action_mask`` info; a model with a grid-relative observation scale acts scaled for this grid while it
    plays (:func:`~sb3_wildfire.algos.torch_layers.rescaled`, with a warning naming both grids). The drones
    observe what the model's record says it observes, unless ``env_kwargs`` name an ``observation``.

    Yields each ``rgb_array`` frame (the first one before any move) with the info of ``drone_0`` at that
    step (``score``, ``episode_length``, ...), so a writer can take the frames as they come and the
    memory does not grow with the fire. ``annotate=True`` puts each frame under a strip with its step and
    the score so far (:func:`~sb3_wildfire.envs.render.overlay`).
    """
    check_seed("seed", seed)
    env_kwargs = with_model_observation(model, env_kwargs)
    env = WildfireParallelEnv(render_mode="rgb_array", **env_kwargs)  # bad keywords fail here, not at the first frame
    return _frames(env, model, seed, deterministic, annotate)


def _frames(
    env: WildfireParallelEnv, model: Any, seed: int | None, deterministic: bool, annotate: bool
) -> Iterator[tuple[np.ndarray, dict[str, Any]]]:
    """Yield the frames of :func:`play_episode` with ``model`` scaled for the env's grid (a grid-relative scale)."""
    with scaled_for(model, env.config):
        yield from _play(env, model, seed, deterministic, annotate)


def _play(
    env: WildfireParallelEnv, model: Any, seed: int | None, deterministic: bool, annotate: bool
) -> Iterator[tuple[np.ndarray, dict[str, Any]]]:
    """Yield the frames of :func:`play_episode`, with ``drone_0``'s info at each."""
    observations, infos = env.reset(seed=seed)
    info = infos["drone_0"]
    masked = takes_action_masks(model)
    state, starts = None, np.ones(len(env.agents), dtype=bool)

    def frame() -> np.ndarray:
        picture = env._frame()
        if not annotate:
            return picture
        text = f"step {info['episode_length']}   score {info['score']:.3f}"
        if not env.agents and info["episode_length"]:
            text += " (final)"
        return overlay(picture, text)

    yield frame(), info
    while env.agents:
        batch = _stacked([observations[agent] for agent in env.agents])
        masks = {}
        if masked:
            masks["action_masks"] = np.stack([infos[agent]["action_mask"] for agent in env.agents]).astype(bool)
        actions, state = model.predict(batch, state=state, episode_start=starts, deterministic=deterministic, **masks)
        starts = np.zeros(len(env.agents), dtype=bool)
        observations, _, _, _, infos = env.step(dict(zip(env.agents, np.asarray(actions).reshape(-1).tolist(), strict=True)))
        info = infos["drone_0"]
        yield frame(), info


def _stacked(observations: list[Any]) -> Any:
    """Return the drones' observations as one batch, key by key for a ``Dict`` observation."""
    if isinstance(observations[0], dict):
        return {key: np.stack([observation[key] for observation in observations]) for key in observations[0]}
    return np.stack(observations)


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
    (:func:`~sb3_wildfire.envs.render.overlay`). :func:`play_episode` gives the frames one at a time.
    """
    if max_frames is not None:
        check_int("max_frames", max_frames, 1)
    frames: list[np.ndarray] = []
    info: dict[str, Any] = {}
    for picture, last in play_episode(model, seed=seed, deterministic=deterministic, annotate=annotate, **env_kwargs):
        frames.append(picture)
        info = last
    if max_frames is not None and len(frames) > max_frames:
        keep = np.linspace(0, len(frames) - 1, max_frames).round().astype(int)
        frames = [frames[i] for i in keep]
    return frames, info
