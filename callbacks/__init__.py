"""Stable-Baselines3 callbacks for the wildfire envs, installed as ``sb3_wildfire.callbacks``."""

__all__: list[str] = []
