"""Deprecated alias of :mod:`sb3_wildfire.hyperparams`, kept so that code and model files of version 0.1 keep working.

Models saved by version 0.1 (the shipped MADQN among them) name ``sb3_wildfire.policies.ScaledObservation``
as their features extractor; it resolves to :class:`sb3_wildfire.torch_layers.ScaledObservation` silently.
"""

from sb3_wildfire.common.compat import moved_module

__getattr__, __dir__, _moved = moved_module(
    __name__,
    "sb3_wildfire.hyperparams",
    renamed={"ScaledObservation": ("sb3_wildfire.torch_layers", "ScaledObservation")},
    silent=frozenset({"ScaledObservation"}),
)
__all__ = _moved
