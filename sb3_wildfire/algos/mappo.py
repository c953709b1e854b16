"""MAPPO's policy for SB3's ``PPO``: an actor of the drone's own features, a critic of the whole forest.

With :class:`~sb3_wildfire.envs.global_state.GlobalStateVecEnv` every slot observes ``{"obs": ..., "state": ...}``.
:class:`CentralCriticPolicy` gives the actor ``"obs"`` only (scaled as
:class:`~sb3_wildfire.algos.torch_layers.ScaledObservation` scales it) and the critic ``"state"`` only, as
Yu et al. (2022, "The Surprising Effectiveness of PPO in Cooperative Multi-Agent Games") centralise MAPPO's
value function: the critic trains on the global state, the actor alone acts, so a trained policy acts from each
drone's own observation.
"""

from __future__ import annotations

from typing import Any

import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, FlattenExtractor
from torch import nn

from sb3_wildfire.algos.torch_layers import ScaledObservation

__all__ = ["ActorCriticMlp", "CentralCriticPolicy", "DictEntry", "StateCNN", "StateFlatten"]


def _entry(observation_space: spaces.Space, key: str) -> spaces.Space:
    if not isinstance(observation_space, spaces.Dict) or key not in observation_space.spaces:
        keys = list(observation_space.spaces) if isinstance(observation_space, spaces.Dict) else None
        raise ValueError(
            f"`key` {key!r} must be an entry of a Dict observation space, got {type(observation_space).__name__}"
            + (f" with entries {keys}" if keys is not None else "")
        )
    return observation_space[key]


class DictEntry(ScaledObservation):
    """:class:`~sb3_wildfire.algos.torch_layers.ScaledObservation` of one entry of a ``Dict`` observation (the actor's).

    :param observation_space: the ``Dict`` observation space
    :param key: the entry it reads (``"obs"``: the drone's own features)
    :param scale: one factor per feature of that entry, ``"grid"`` or ``None`` (as ScaledObservation takes it)
    """

    def __init__(self, observation_space: spaces.Space, key: str = "obs", scale: list[float] | str | None = None) -> None:
        super().__init__(_entry(observation_space, key), scale)
        self.key = key

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:  # type: ignore[override]
        return super().forward(observations[self.key])


class StateFlatten(FlattenExtractor):
    """The ``"state"`` entry of a ``Dict`` observation, flattened (for a critic that is an MLP of the whole grid).

    :param observation_space: the ``Dict`` observation space
    :param key: the entry it reads
    """

    def __init__(self, observation_space: spaces.Space, key: str = "state") -> None:
        super().__init__(_entry(observation_space, key))
        self.key = key

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:  # type: ignore[override]
        return super().forward(observations[self.key])


class StateCNN(BaseFeaturesExtractor):
    """Convolutions over the ``"state"`` planes of a ``Dict`` observation, flattened (the critic's extractor).

    Each layer is ``(channels, kernel, stride)``, a convolution padded by ``(kernel - stride + 1) // 2`` and a
    ReLU. The default, one 4x4 convolution of stride 4 into 32 channels, turns a 32 x 32 grid into 32 x 8 x 8
    = 2,048 features: on CPU an update of it costs a third of two 3x3 convolutions of stride 2 (16 and 32
    channels) to the same size, and less than a 512-256 MLP of the flattened grid (docs/guides/algorithms.md).

    :param observation_space: the ``Dict`` observation space
    :param key: the entry it reads, a ``(planes, N, N)`` Box
    :param layers: ``(channels, kernel, stride)`` of each convolution
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        key: str = "state",
        layers: list[tuple[int, int, int]] | tuple[tuple[int, int, int], ...] = ((32, 4, 4),),
    ) -> None:
        entry = _entry(observation_space, key)
        shape = entry.shape or ()
        if len(shape) != 3:
            raise ValueError(f"`key` {key!r} must be an entry of shape (planes, N, N), got {shape}")
        specs = [tuple(int(n) for n in layer) for layer in layers]
        if not specs or any(len(spec) != 3 or min(spec) < 1 for spec in specs):
            raise ValueError(f"`layers` must be one or more (channels, kernel, stride) of ints >= 1, got {layers!r}")
        height, width = shape[1], shape[2]
        for _, kernel, stride in specs:
            padding = (kernel - stride + 1) // 2
            height, width = (height + 2 * padding - kernel) // stride + 1, (width + 2 * padding - kernel) // stride + 1
        if height < 1 or width < 1:
            raise ValueError(f"`layers` {layers!r} shrink the {shape[1]} x {shape[2]} grid to nothing")
        super().__init__(observation_space, specs[-1][0] * height * width)
        modules: list[nn.Module] = []
        previous = shape[0]
        for channels, kernel, stride in specs:
            modules += [nn.Conv2d(previous, channels, kernel, stride, (kernel - stride + 1) // 2), nn.ReLU()]
            previous = channels
        self.cnn = nn.Sequential(*modules, nn.Flatten())
        self.key = key

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:  # type: ignore[override]
        return self.cnn(observations[self.key])


class ActorCriticMlp(nn.Module):
    """SB3's ``MlpExtractor`` with inputs of their own sizes for the actor and the critic.

    :param pi_dim: the actor's features
    :param vf_dim: the critic's features
    :param net_arch: hidden layers, ``{"pi": [...], "vf": [...]}`` or one list for both
    :param activation_fn: the activation after each hidden layer
    """

    def __init__(
        self, pi_dim: int, vf_dim: int, net_arch: list[int] | dict[str, list[int]], activation_fn: type[nn.Module]
    ) -> None:
        super().__init__()
        if isinstance(net_arch, dict):
            pi_layers, vf_layers = net_arch.get("pi", []), net_arch.get("vf", [])
        else:
            pi_layers = vf_layers = net_arch
        self.policy_net, self.latent_dim_pi = self._mlp(pi_dim, pi_layers, activation_fn)
        self.value_net, self.latent_dim_vf = self._mlp(vf_dim, vf_layers, activation_fn)

    @staticmethod
    def _mlp(size: int, layers: list[int], activation_fn: type[nn.Module]) -> tuple[nn.Sequential, int]:
        modules: list[nn.Module] = []
        for units in layers:
            modules += [nn.Linear(size, units), activation_fn()]
            size = units
        return nn.Sequential(*modules), size

    def forward(self, features: tuple[torch.Tensor, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        pi_features, vf_features = features
        return self.forward_actor(pi_features), self.forward_critic(vf_features)

    def forward_actor(self, features: torch.Tensor) -> torch.Tensor:
        return self.policy_net(features)

    def forward_critic(self, features: torch.Tensor) -> torch.Tensor:
        return self.value_net(features)


class CentralCriticPolicy(ActorCriticPolicy):
    """An actor-critic policy whose actor and critic read different entries of a ``Dict`` observation.

    The actor's extractor is SB3's ``features_extractor_class`` (default :class:`DictEntry` of ``"obs"``),
    the critic's ``critic_extractor_class`` (default :class:`StateCNN` of ``"state"``); ``net_arch`` gives
    each its own hidden layers over its own features (:class:`ActorCriticMlp`). The extractors are never
    shared. ``predict`` and ``get_distribution`` run the actor only; the values, the critic only. The other
    parameters are SB3's ``ActorCriticPolicy``'s.

    :param observation_space: a ``Dict`` observation space (:class:`~sb3_wildfire.envs.global_state.GlobalStateVecEnv`'s)
    :param action_space: the action space
    :param lr_schedule: the learning rate schedule
    :param critic_extractor_class: the critic's features extractor
    :param critic_extractor_kwargs: its keyword arguments
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Space,
        lr_schedule: Any,
        *args: Any,
        critic_extractor_class: type[BaseFeaturesExtractor] = StateCNN,
        critic_extractor_kwargs: dict[str, Any] | None = None,
        **kwargs: Any,
    ) -> None:
        if not isinstance(observation_space, spaces.Dict):
            name = type(observation_space).__name__
            raise ValueError(f"CentralCriticPolicy needs a Dict observation space (GlobalStateVecEnv's), got {name}")
        if kwargs.get("share_features_extractor", False):
            raise ValueError("`share_features_extractor` must be False: the actor and the critic read different entries")
        kwargs["share_features_extractor"] = False
        kwargs.setdefault("features_extractor_class", DictEntry)
        # read by _build, which ActorCriticPolicy.__init__ calls
        self.critic_extractor_class = critic_extractor_class
        self.critic_extractor_kwargs = dict(critic_extractor_kwargs or {})
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)

    def _build(self, lr_schedule: Any) -> None:
        # ActorCriticPolicy made the critic's extractor of the actor's class: the critic's own replaces it
        # before the networks, their initialisation and the optimizer are made
        self.vf_features_extractor = self.critic_extractor_class(self.observation_space, **self.critic_extractor_kwargs)
        super()._build(lr_schedule)

    def _build_mlp_extractor(self) -> None:
        self.mlp_extractor = ActorCriticMlp(  # type: ignore[assignment]
            self.pi_features_extractor.features_dim,
            self.vf_features_extractor.features_dim,
            self.net_arch,  # type: ignore[arg-type]
            self.activation_fn,
        ).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(critic_extractor_class=self.critic_extractor_class, critic_extractor_kwargs=self.critic_extractor_kwargs)
        return data
