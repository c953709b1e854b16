"""A run that starts from a saved model's policy (``train(init_model=...)``)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sb3_wildfire.algos import ALGORITHMS
from sb3_wildfire.runs.config import CONFIG
from sb3_wildfire.runs.model_files import ModelFileError, algo_of_model_file, load_model

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

__all__ = ["load_init_model", "start_from"]


def load_init_model(
    init_model: str | os.PathLike, algo: str, device: str, sha256: str | None = None
) -> tuple[BaseAlgorithm, dict[str, str]]:
    """Load the model a new run of ``algo`` starts from (``train(init_model=...)``), and its record for ``config.json``.

    A missing file, or a model of another algorithm than ``algo`` (a guided algorithm's and the one it guides
    are the same policy), is refused; with ``sha256`` (a run started again from step 0), so is a file that
    changed since. The file is loaded before the run's model is built: SB3's ``load`` seeds the global
    generators with the file's seed, and the new model then seeds them with the run's.
    """
    path = Path(init_model)
    if not path.is_file():
        reason = "is not a file" if os.path.lexists(path) else "does not exist"
        raise FileNotFoundError(f"`init_model` must be a model file saved by SB3 (a .zip), got {str(path)!r}, which {reason}")
    try:
        file_algo = algo_of_model_file(path)  # a zip of SB3's entries, checked before a byte of it is hashed
    except ModelFileError as error:
        raise ModelFileError(f"`init_model`: {error}") from None
    digest = _sha256(path)
    if sha256 is not None and digest != sha256:
        raise ValueError(
            f"`init_model` {str(path)!r} has changed since the run started from it: its sha256 is {digest}, "
            f"the run's {CONFIG} records {sha256}"
        )
    try:
        model = load_model(path, algo=file_algo, device=device)
    except ModelFileError as error:
        raise ModelFileError(f"`init_model`: {error}") from None
    family = {name for name in ALGORITHMS if (ALGORITHMS[name].guides or name) == (ALGORITHMS[algo].guides or algo)}
    if file_algo not in family:
        raise ValueError(
            f"`init_model` must be a model of {sorted(family)} for a run of {algo!r}, got a {file_algo!r} model: {str(path)!r}"
        )
    return model, {"path": os.path.abspath(path), "sha256": digest}


def _sha256(path: Path) -> str:
    """Return the sha256 of the file at ``path``, read in chunks of 1 MiB."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for chunk in iter(lambda: handle.read(1 << 20), b""):
            digest.update(chunk)
    return digest.hexdigest()


def start_from(model: BaseAlgorithm, init: BaseAlgorithm, init_model: str, grid_size: int) -> None:
    """Set the parameters of ``model``'s policy to those of ``init``'s (``train(init_model=...)``), in place.

    ``init``'s grid-relative observation scales are first rescaled for ``grid_size``, as
    :func:`~sb3_wildfire.algos.torch_layers.rescale_for` does (a fixed scale is copied as it is), then its state dict
    is loaded with SB3's own ``policy.load_state_dict``; a target network (``q_net_target``,
    ``quantile_net_target``) starts equal to its online network. A policy of another architecture (other
    ``net_arch``, features extractor, observation shape or action space) raises ``ValueError`` naming what differs.
    """
    import torch
    from gymnasium import spaces

    from sb3_wildfire.algos.torch_layers import ScaledObservation, rescale_for

    def shapes(space: spaces.Space) -> Any:
        return {key: box.shape for key, box in space.spaces.items()} if isinstance(space, spaces.Dict) else space.shape

    where = f"`init_model` {init_model!r}"
    if shapes(init.observation_space) != shapes(model.observation_space) or init.action_space != model.action_space:
        raise ValueError(
            f"{where} must observe and act as this run's policy ({shapes(model.observation_space)}, {model.action_space}), "
            f"got a policy of {shapes(init.observation_space)}, {init.action_space}"
        )
    theirs = {key: tuple(value.shape) for key, value in init.policy.state_dict().items()}
    ours = {key: tuple(value.shape) for key, value in model.policy.state_dict().items()}
    if theirs != ours:
        differ = sorted(key for key in ours.keys() | theirs.keys() if ours.get(key) != theirs.get(key))
        shown = "; ".join(f"{key}: {theirs.get(key, 'none')} in the file, {ours.get(key, 'none')} here" for key in differ[:3])
        raise ValueError(
            f"{where} must hold a policy of this run's architecture (net_arch, features extractor), got other "
            f"parameters: {shown}{'; ...' if len(differ) > 3 else ''}"
        )
    rescale_for(init, grid_size)
    model.policy.load_state_dict(init.policy.state_dict())
    extractors = [[m for m in policy.modules() if isinstance(m, ScaledObservation)] for policy in (model.policy, init.policy)]
    for ours_module, theirs_module in zip(*extractors, strict=True):
        ours_module.grid_relative = theirs_module.grid_relative  # the file's scale, rescaled or fixed, is the run's now
    for name, target in model.policy.named_children():
        online = getattr(model.policy, name.removesuffix("_target"), None)
        if name.endswith("_target") and isinstance(online, torch.nn.Module):
            target.load_state_dict(online.state_dict())
