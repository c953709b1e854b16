"""sb3-contrib's ARS on the parameter-sharing vector env, with its timesteps and callbacks counted per slot-step.

sb3-contrib's ``ARS`` adds the number of slots to ``num_timesteps`` at each per-slot call of ``evaluate_policy``'s
callback; this ``ARS`` counts one timestep per slot-step and calls the callbacks once per vector step, as the other
algorithms do, and searches around a loaded model's weights (docs/guides/algorithms.md, "ARS").
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sb3_contrib import ARS as _ContribARS
from stable_baselines3.common.callbacks import BaseCallback

__all__ = ["ARS"]


class _WithoutRolloutStart:
    """A callback as it is, but for ``on_rollout_start``, which :meth:`ARS._do_one_update` has already called."""

    def __init__(self, callback: BaseCallback) -> None:
        self._callback = callback

    def on_rollout_start(self) -> None:
        pass

    def __getattr__(self, name: str) -> Any:
        return getattr(self._callback, name)


class ARS(_ContribARS):
    """sb3-contrib's :class:`sb3_contrib.ARS` counting one timestep per slot-step and one callback step per vector step."""

    _last_step_infos: Any = None

    def _trigger_callback(
        self, _locals: dict[str, Any], _globals: dict[str, Any], callback: BaseCallback, n_envs: int
    ) -> None:
        infos = _locals["infos"]
        if infos is not self._last_step_infos:  # the first call of a new vector step: count all its calls
            self._last_step_infos = infos
            # evaluate_policy calls once per slot still short of its episodes, from the first such slot on
            self.num_timesteps += int(np.count_nonzero(_locals["episode_counts"] < _locals["episode_count_targets"]))
            callback.update_locals({"dones": _locals["dones"], "infos": infos, "rewards": _locals["rewards"]})
            callback.on_step()

    def set_parameters(self, load_path_or_dict: Any, exact_match: bool = True, device: Any = "auto") -> None:
        """Load the policy's weights as sb3-contrib does, and make them the centre of the next candidates.

        sb3-contrib's ``load`` sets ``weights`` (the centre of the search) from the freshly built policy before
        loading the saved one, so a loaded model would go on searching around its initial weights.
        """
        import torch as th

        super().set_parameters(load_path_or_dict, exact_match=exact_match, device=device)
        self.weights = th.nn.utils.parameters_to_vector(self.policy.parameters()).detach()  # type: ignore[assignment]

    def _do_one_update(self, callback: BaseCallback, async_eval: Any) -> None:
        callback.on_rollout_start()  # before the directions are drawn: the state here is a whole update's
        super()._do_one_update(callback, async_eval)

    def evaluate_candidates(self, candidate_weights: Any, callback: BaseCallback, async_eval: Any) -> Any:
        return super().evaluate_candidates(candidate_weights, _WithoutRolloutStart(callback), async_eval)  # type: ignore[arg-type]

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "_last_step_infos"]
