"""The wildfire model's parameters: one validated record shared by every face of the simulator."""

from __future__ import annotations

import dataclasses
import math
import numbers
import os
import sys
import warnings
from typing import Any

__all__ = ["RENDER_MODES", "WildfireConfig"]

RENDER_MODES = ("human", "rgb_array", "ansi")


_PACKAGE = os.path.dirname(os.path.abspath(__file__))


def user_stacklevel() -> int:
    """The ``stacklevel`` that makes a warning raised here point at the first caller outside the package
    (and outside the code ``dataclasses`` generates), where the user's call is."""
    frame = sys._getframe(1)
    level = 1
    while frame is not None:
        code = frame.f_code
        generated = code.co_filename.startswith("<") and code.co_name == "__init__"  # the dataclass's __init__
        if not (code.co_filename.startswith(_PACKAGE) or generated):
            return level
        frame = frame.f_back  # type: ignore[assignment]
        level += 1
    return 1


def _check_int(name: str, value: Any, low: int, high: int | None = None) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"`{name}` must be an int, got {value!r} of type {type(value).__name__}")
    value = int(value)
    if value < low or (high is not None and value > high):
        allowed = f">= {low}" if high is None else f"in [{low}, {high}]"
        raise ValueError(f"`{name}` must be {allowed}, got {value}")
    return value


def _check_float(
    name: str,
    value: Any,
    low: float,
    high: float | None = None,
    *,
    low_open: bool = False,
) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"`{name}` must be a float, got {value!r} of type {type(value).__name__}")
    value = float(value)
    too_low = value <= low if low_open else value < low
    too_high = high is not None and value > high
    if not math.isfinite(value) or too_low or too_high:
        left = "(" if low_open else "["
        if high is None:
            allowed = f"> {low}" if low_open else f">= {low}"
        else:
            allowed = f"in {left}{low}, {high}]"
        raise ValueError(f"`{name}` must be a finite float {allowed}, got {value}")
    return value


def _check_bool(name: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise TypeError(f"`{name}` must be a bool, got {value!r} of type {type(value).__name__}")
    return value


@dataclasses.dataclass(frozen=True)
class WildfireConfig:
    """Every constant of the wildfire model, validated on construction.

    Wrong types raise ``TypeError`` and out-of-range values ``ValueError``, both naming the argument,
    the value and what is allowed. Legal but unusual values emit a ``UserWarning`` saying why.
    The meaning of each field is documented in :mod:`sb3_wildfire.wildfire`.
    """

    grid_size: int = 32
    n_drones: int = 5
    ignition_rate: float = 0.25
    burnout_rate: float = 0.1
    density_sigma: float = 10.0
    min_ignition_density: float = 0.5
    temperature_sigma: float = 1.0
    cooling: float = 0.965
    max_temperature: float = 100.0
    retardant_threshold: float = 1.0
    help_feature: bool = True
    log_temperature: bool = True
    max_cycles: int = 500

    def __post_init__(self) -> None:
        checked = {
            "grid_size": _check_int("grid_size", self.grid_size, 5, 1024),
            "n_drones": _check_int("n_drones", self.n_drones, 0, 1024),
            "ignition_rate": _check_float("ignition_rate", self.ignition_rate, 0.0, 1.0),
            "burnout_rate": _check_float("burnout_rate", self.burnout_rate, 0.0, 1.0),
            "density_sigma": _check_float("density_sigma", self.density_sigma, 0.0),
            "min_ignition_density": _check_float("min_ignition_density", self.min_ignition_density, 0.0, 0.9),
            "temperature_sigma": _check_float("temperature_sigma", self.temperature_sigma, 0.0),
            "cooling": _check_float("cooling", self.cooling, 0.0, 1.0),
            "max_temperature": _check_float("max_temperature", self.max_temperature, 0.0, low_open=True),
            "retardant_threshold": _check_float("retardant_threshold", self.retardant_threshold, 0.0),
            "help_feature": _check_bool("help_feature", self.help_feature),
            "log_temperature": _check_bool("log_temperature", self.log_temperature),
            "max_cycles": _check_int("max_cycles", self.max_cycles, 1),
        }
        for name, value in checked.items():
            object.__setattr__(self, name, value)
        self._warn_unusual()

    def _warn_unusual(self) -> None:
        if self.max_cycles < 50:
            warnings.warn(
                f"`max_cycles`={self.max_cycles} is below 50: most fires are cut before they end, "
                "so scores mostly measure the step cap (cells still burning count as burned)",
                UserWarning,
                stacklevel=user_stacklevel(),
            )
        if self.retardant_threshold >= self.cooling * self.max_temperature:
            warnings.warn(
                f"`retardant_threshold`={self.retardant_threshold} is at or above the hottest reachable "
                f"temperature ({self.cooling * self.max_temperature:g}): drones can never drop retardant",
                UserWarning,
                stacklevel=user_stacklevel(),
            )
        if self.burnout_rate == 0.0:
            warnings.warn(
                "`burnout_rate`=0: fires never burn out by themselves and end only by drones or `max_cycles`",
                UserWarning,
                stacklevel=user_stacklevel(),
            )
        if self.min_ignition_density > 0.75:
            warnings.warn(
                f"`min_ignition_density`={self.min_ignition_density} is above 0.75: few vegetation maps "
                "pass, so resets redraw many maps (and fail after 10,000 draws)",
                UserWarning,
                stacklevel=user_stacklevel(),
            )

    def require_drones(self) -> WildfireConfig:
        """This config, after checking it has at least one drone (the faces with agents need one)."""
        if self.n_drones < 1:
            raise ValueError(f"`n_drones` must be >= 1, got {self.n_drones}")
        return self

    @property
    def ignition_point(self) -> tuple[int, int]:
        """Row and column of the centre of the 3x3 start fire."""
        return self.grid_size // 2, self.grid_size // 2

    def replace(self, **changes: Any) -> WildfireConfig:
        """A copy with some fields changed (and validated again)."""
        return dataclasses.replace(self, **changes)


def check_render_mode(render_mode: Any, allowed: tuple[str, ...] = RENDER_MODES) -> str | None:
    """Validate ``render_mode``: ``None`` or one of ``allowed``."""
    if render_mode is not None and render_mode not in allowed:
        raise ValueError(f"`render_mode` must be None or one of {list(allowed)}, got {render_mode!r}")
    return render_mode
