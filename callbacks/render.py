"""Log a rendered evaluation fire to TensorBoard."""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import Image, Video

from sb3_wildfire.common.extras import MissingExtraError
from sb3_wildfire.common.validation import check_choice, check_int
from sb3_wildfire.envs.config import WildfireConfig
from sb3_wildfire.envs.render import legend, montage
from sb3_wildfire.evaluation.episodes import record_episode

__all__ = ["RenderEpisodeCallback"]


class RenderEpisodeCallback(BaseCallback):
    """Every ``render_freq`` calls, play one fire greedily and log it to TensorBoard.

    ``mode="image"`` logs ``render/episode``, a montage of ``n_frames`` evenly spaced frames, each under its
    step and score so far, with a key to the colours (with Pillow, a dependency); ``mode="video"`` logs the
    whole fire as a video (needs moviepy: the ``video`` extra). The fire is the same at every call
    (``seed``), so progress is easy to compare.

    ``render_freq`` counts calls of the callback, that is vector-env steps (``n_envs * n_drones``
    timesteps each).

    :param render_freq: calls between renders
    :param env_kwargs: environment keyword arguments of the rendered fire
    :param mode: ``"image"`` or ``"video"``
    :param n_frames: frames in the montage
    :param seed: seed of the rendered fire
    :param verbose: 0 silent, 1 a line per render
    """

    def __init__(
        self,
        *,
        render_freq: int = 10_000,
        env_kwargs: dict[str, Any] | None = None,
        mode: str = "image",
        n_frames: int = 6,
        seed: int = 0,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose=verbose)
        check_choice("mode", mode, ("image", "video"))
        check_int("render_freq", render_freq, 1)
        check_int("n_frames", n_frames, 1)
        self.render_freq = render_freq
        self.env_kwargs = dict(env_kwargs or {})
        WildfireConfig(**self.env_kwargs).require_drones()  # fail now, not at the first render
        self.mode = mode
        self.n_frames = n_frames
        self.seed = seed
        _check_dependency(mode)

    def _on_step(self) -> bool:
        if self.n_calls % self.render_freq == 0:
            self.log_episode()
        return True

    def log_episode(self) -> None:
        """Play one fire now and log it."""
        frames, info = record_episode(
            self.model,
            seed=self.seed,
            max_frames=self.n_frames if self.mode == "image" else None,
            annotate=True,
            **self.env_kwargs,
        )
        if self.mode == "image":
            tiles = montage(frames)
            picture = np.concatenate([tiles, legend(tiles.shape[1])], axis=0)
            self.logger.record("render/episode", Image(picture, "HWC"), exclude=("stdout", "log", "json", "csv"))
        else:
            import torch

            video = torch.as_tensor(np.stack(frames)).permute(0, 3, 1, 2).unsqueeze(0)
            self.logger.record("render/episode", Video(video, fps=10), exclude=("stdout", "log", "json", "csv"))
        self.logger.record("render/score", info.get("score", float("nan")))
        if self.verbose >= 1:
            print(f"Rendered a fire at {self.num_timesteps} timesteps: score {info.get('score', float('nan')):.3f}")
        self.logger.dump(self.num_timesteps)


def _check_dependency(mode: str) -> None:
    if mode == "image":
        try:
            import PIL  # noqa: F401
        except ImportError as error:
            raise MissingExtraError(
                "RenderEpisodeCallback(mode='image') needs Pillow, a dependency of sb3-wildfire: pip install 'pillow>=10,<14'"
            ) from error
    else:
        try:
            import moviepy  # noqa: F401
        except ImportError as error:
            raise MissingExtraError(
                "RenderEpisodeCallback(mode='video') needs moviepy: install the `video` extra, "
                "pip install 'sb3-wildfire[video]'"
            ) from error
