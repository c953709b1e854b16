"""The hyperparameter search on Optuna: one study, in a storage any number of workers share.

A trial trains an algorithm with a point of its search space (:data:`sb3_wildfire.algos.presets.SEARCH_SPACES`)
merged over its preset and is scored by the mean score of evaluation fires; the guide "Tuning and sweeps" of
the documentation says how to run one.
"""

from __future__ import annotations

import inspect
import json
import os
import re
import socket
import time
from typing import TYPE_CHECKING, Any
from urllib.parse import unquote

import numpy as np

from sb3_wildfire.algos import ALGORITHMS, ALGOS, PRESETS, algo_names
from sb3_wildfire.common.extras import MissingExtraError
from sb3_wildfire.common.validation import check_choice, check_device, check_int, check_seed, check_threads
from sb3_wildfire.envs.drones import N_ACTIONS
from sb3_wildfire.evaluation import EVAL_SEED, evaluate
from sb3_wildfire.runs import json_ready
from sb3_wildfire.runs.train import train, wrap_for_hyperparams

#: ``train``'s parameters: a trial trains with the same forests and evaluation fires by default.
_TRAIN_DEFAULTS = inspect.signature(train).parameters

if TYPE_CHECKING:
    import optuna

__all__ = [
    "STORAGE_VARIABLE",
    "JournalFileError",
    "best_hyperparams",
    "check_study_space",
    "check_tunable",
    "describe",
    "import_optuna",
    "make_storage",
    "mask_url",
    "objective",
    "open_study",
    "run_worker",
]

_RDB_SCHEMES = ("sqlite", "postgresql", "postgres", "mysql")
#: The environment variable the README suggests for ``--storage env:SB3_WILDFIRE_STORAGE`` (any name works).
STORAGE_VARIABLE = "SB3_WILDFIRE_STORAGE"


def import_optuna() -> Any:
    """Return the ``optuna`` module, or raise ``ImportError`` naming the extra that installs it."""
    try:
        import optuna
    except ImportError as error:
        raise MissingExtraError(
            "the hyperparameter search needs Optuna: install the `tune` extra, pip install 'sb3-wildfire[tune]'"
        ) from error
    return optuna


#: What comes before a URL's authority: a scheme and its slashes (``postgresql://``, ``postgresql:/``).
_SCHEME = re.compile(r"[A-Za-z][A-Za-z0-9+.-]*:/+")
#: A password in a URL's query (``?password=...``, also ``passwd`` and ``pwd``), as SQLAlchemy passes them on.
_QUERY_PASSWORD = re.compile(r"(?i)(?<![^?&])((?:password|passwd|pwd)=)([^&]*)")


def _password_span(url: str) -> tuple[int, int] | None:
    """Return where the password of ``url`` (``user:PASSWORD@host``) starts and ends, or ``None``.

    This is SQLAlchemy's parse (:func:`sqlalchemy.engine.make_url`: the user name runs to the first ``:``
    and holds no ``/``; the password follows), except that the password runs to the *last* ``@`` rather than
    the first, so a password holding ``@``, ``?``, ``//`` or ``:`` is masked whole, however it is read.
    """
    scheme = _SCHEME.match(url)
    start = scheme.end() if scheme else 0
    colon = url.find(":", start)
    if colon < 0 or "/" in url[start:colon]:
        return None
    end = url.rfind("@", colon)
    return (colon + 1, end) if end >= 0 else None


def _password(url: str) -> str:
    """Return the password of ``url`` as written (``user:PASSWORD@host``), or ``""``."""
    span = _password_span(url)
    return url[span[0] : span[1]] if span else ""


def _query(url: str) -> tuple[str, str]:
    """Split ``url`` before the query (the first ``?`` after the password, if any): ``(main, "?query")``."""
    span = _password_span(url)
    question = url.find("?", span[1] if span else 0)
    return (url, "") if question < 0 else (url[:question], url[question:])


def mask_url(url: str) -> str:
    """Return ``url`` with every password replaced by ``***``, for printing.

    Both ``user:PASSWORD@host`` (whatever the slashes before it, and whatever the password holds: ``@``,
    ``?``, ``//``) and a ``password=`` query parameter.
    """
    span = _password_span(url)
    if span:
        url = f"{url[: span[0]]}***{url[span[1] :]}"
    main, query = _query(url)
    return main + _QUERY_PASSWORD.sub(r"\1***", query)


def _without_secret(text: str, url: str) -> str:
    """Return ``text`` with the passwords of ``url`` masked wherever they appear (drivers may echo them)."""
    secrets = {_password(url), *(value for _, value in _QUERY_PASSWORD.findall(_query(url)[1]))}
    text = text.replace(url, mask_url(url))
    for secret in sorted(filter(None, secrets), key=len, reverse=True):
        text = text.replace(secret, "***").replace(unquote(secret), "***")
    return text


class JournalFileError(ValueError):
    """An Optuna journal file that is damaged, or crafted: its log does not replay."""


def _journal_storage(path: str) -> optuna.storages.JournalStorage:
    """Return Optuna's journal storage of the file at ``path``, whose replay of a bad log raises :class:`JournalFileError`.

    Optuna replays the log on opening and at every read (other workers append to it), trusting each line:
    a damaged or crafted line fails there with an ``AssertionError``, ``KeyError`` or ``TypeError`` deep in
    Optuna. Here any of them is a ``ValueError`` naming the file.
    """
    optuna = import_optuna()
    from optuna.storages.journal import JournalFileBackend

    class CheckedJournalStorage(optuna.storages.JournalStorage):  # type: ignore[misc, name-defined]
        def _sync_with_backend(self) -> None:
            try:
                super()._sync_with_backend()
            except (AssertionError, AttributeError, IndexError, KeyError, TypeError, ValueError) as error:
                raise JournalFileError(
                    f"`storage` journal file {path!r} is damaged or not an Optuna journal: {type(error).__name__}: {error}"
                ) from None

    _check_journal_lines(path)
    return CheckedJournalStorage(JournalFileBackend(path))


def _check_journal_lines(path: str) -> None:
    """Raise :class:`JournalFileError` unless every finished line of the journal at ``path`` is a JSON object.

    Optuna skips a last line that does not decode (it takes it for a write in progress) and appends after
    it, which breaks the file for good; a write in progress has no line end yet, so a finished line that
    does not decode is damage, refused before anything is written.
    """
    if not os.path.isfile(path):
        return  # Optuna creates it
    with open(path, "rb") as handle:
        for number, line in enumerate(handle, start=1):
            if not line.endswith(b"\n"):
                break  # a worker is writing it
            try:
                entry = json.loads(line)
            except ValueError as error:
                entry = error
            if not isinstance(entry, dict):
                raise JournalFileError(
                    f"`storage` journal file {path!r} is damaged or not an Optuna journal: line {number} is not a JSON object"
                )


def make_storage(url: str | None) -> optuna.storages.BaseStorage | None:
    """Return an Optuna storage for ``url``.

    ``None`` is in memory (one process); ``journal:PATH`` or a path ending in ``.log``/``.journal`` a journal
    file; an SQLAlchemy URL (``sqlite:///...``, ``postgresql://...``, ``mysql://...``) a database;
    ``env:NAME`` the URL held by the environment variable ``NAME`` (e.g. :data:`STORAGE_VARIABLE`), which
    keeps a password off the command line and out of the process list. Anything else, or a server that does
    not answer, raises ``ValueError``; its message shows the URL with the password masked (:func:`mask_url`).
    """
    if url is None:
        return None
    if url.startswith("env:"):
        name = url.removeprefix("env:")
        value = os.environ.get(name, "") if name else ""
        if not value:
            raise ValueError(
                f"`storage` {url!r} names an environment variable that is not set or empty: "
                f"set it to the storage URL, e.g. export {name or STORAGE_VARIABLE}=postgresql://user:password@host/db"
            )
        url = value
    optuna = import_optuna()
    if url.startswith("journal:") or url.endswith((".log", ".journal")):
        path = url.removeprefix("journal:")
        if not path:
            raise ValueError(f"`storage` journal URL needs a file path, got {url!r}")
        folder = os.path.dirname(os.path.abspath(path))
        if not os.path.isdir(folder):
            raise ValueError(f"`storage` journal file {path!r}: folder {folder!r} does not exist")
        return _journal_storage(path)
    scheme = url.split(":", 1)[0].split("+", 1)[0]
    if "://" not in url or scheme not in _RDB_SCHEMES:
        raise ValueError(
            f"`storage` must be journal:PATH, a .log file, or an SQLAlchemy URL with scheme {list(_RDB_SCHEMES)}, "
            f"got {mask_url(url)!r}"
        )
    if scheme in ("postgresql", "postgres") and url.split("://", 1)[0] in ("postgresql", "postgres"):
        url = "postgresql+psycopg" + url[url.index("://") :]  # the driver of the `postgres` extra (psycopg 3)
    try:
        return optuna.storages.RDBStorage(url, engine_kwargs={"pool_pre_ping": True})
    except Exception as error:  # SQLAlchemy and driver errors have many types
        reason = _without_secret(str(error).splitlines()[0] if str(error) else "", url)
        raise ValueError(f"`storage` {mask_url(url)!r} could not be opened: {type(error).__name__}: {reason}") from None


def open_study(
    storage: optuna.storages.BaseStorage | None,
    study_name: str,
    seed: int | None = None,
    sampler: optuna.samplers.BaseSampler | None = None,
) -> optuna.Study:
    """Create the study, or join it if another worker did (also when two create it at the same moment).

    :param storage: where the study lives (:func:`make_storage`)
    :param study_name: the study every worker joins
    :param seed: seed of the default sampler, Optuna's ``RandomSampler`` (the paper's random search). A study
        that has trials already (a rerun, another worker) is drawn from by a generator seeded by ``seed`` and
        the number of its trials, so it draws new parameters rather than the first trials' again; a new study
        with the same seed repeats exactly.
    :param sampler: another sampler (the experiments' grid over jobs)
    """
    optuna = import_optuna()
    given = sampler
    sampler = sampler if sampler is not None else optuna.samplers.RandomSampler(seed=seed)
    try:
        study = optuna.create_study(
            study_name=study_name, storage=storage, direction="maximize", sampler=sampler, load_if_exists=True
        )
    except optuna.exceptions.DuplicatedStudyError:
        if storage is None:  # an in-memory study cannot be duplicated
            raise
        study = optuna.load_study(study_name=study_name, storage=storage, sampler=sampler)
    done = len(study.trials)
    if given is None and seed is not None and done:
        resumed = int(np.random.SeedSequence([seed, done]).generate_state(1)[0])
        study.sampler = optuna.samplers.RandomSampler(seed=resumed)
    return study


def objective(
    trial: optuna.Trial,
    *,
    timesteps: int,
    n_envs: int,
    eval_episodes: int,
    env_kwargs: dict[str, Any],
    guided: bool = False,
    preset: str = "tuned",
    device: str = "cpu",
    algo: str = "dqn",
) -> float:
    """Train ``algo`` with the trial's hyperparameters, then return the mean score over ``eval_episodes`` fires.

    The trial's values are sampled from ``algo``'s space (its registry entry's ``sampler``; for DQN with
    ``preset="paper"``, the paper's random search, :data:`~sb3_wildfire.algos.presets.PRESET_SAMPLERS`) and merged
    over ``preset``'s keyword arguments (:func:`~sb3_wildfire.algos.presets.default_hyperparams`, at the env's
    grid and weather; ``policy_kwargs`` key by key, so the observation scaling stays). With ``guided``, the
    trial also samples heuristic guidance (:func:`~sb3_wildfire.algos.presets.sample_guidance_params`) and trains
    ``guided-dqn``. The keyword arguments the trial trained with are kept in its ``hyperparams`` user
    attribute (:func:`best_hyperparams`). ``device`` is the learner's (``"auto"``, ``"cpu"``, ``"cuda"``).
    """
    # the presets and the env load torch and SB3, which `sb3-wildfire tune --help` does without
    from sb3_wildfire.algos.presets import PRESET_SAMPLERS, default_hyperparams, merge_hyperparams, sample_guidance_params
    from sb3_wildfire.envs.vec_env import WildfireVecEnv

    if guided:
        algo = "guided-dqn"
    plain = WildfireVecEnv(n_envs=n_envs, **ALGORITHMS[algo].env_kwargs_for(env_kwargs))
    config = plain.config
    env = ALGORITHMS[algo].wrap_env(plain)
    params = default_hyperparams(algo, preset, timesteps, config.grid_size, config)
    if preset == "paper":
        sampler = PRESET_SAMPLERS["paper"]
    else:
        sampler = ALGORITHMS["dqn" if guided else algo].load_sampler()
    sampled = sampler(trial, N_ACTIONS, env.num_envs, {})  # the samplers size minibatches by slots
    if guided:
        sampled.update(sample_guidance_params(trial))
    params = merge_hyperparams(params, sampled)
    trial.set_user_attr("hyperparams", json_ready(sampled))
    env = wrap_for_hyperparams(env, params, ALGOS[algo])  # normalize_reward, as train() takes it
    started = time.perf_counter()
    model = ALGOS[algo](ALGORITHMS[algo].policy_class(), env, seed=trial.number, device=device, **params)
    model.learn(timesteps)
    result = evaluate(model, eval_episodes, seed=EVAL_SEED, **env_kwargs)
    trial.set_user_attr("score_ci95", result.score_ci95)
    trial.set_user_attr("wall_clock_s", time.perf_counter() - started)
    trial.set_user_attr("worker", f"{socket.gethostname()}:{os.getpid()}")
    trial.set_user_attr("timesteps", model.num_timesteps)
    return result.mean_score


def check_study_space(study: optuna.Study, preset: str, guided: bool, algo: str = "dqn") -> None:
    """Record the study's search space (``algo``, ``preset``, ``guided``) on a new study, or check it on a joined one.

    A new study of the tuned space (not guided) gets the algorithm's preset as its first trial
    (:func:`~sb3_wildfire.algos.presets.preset_trial`, with the user attribute ``preset_trial``). A study
    created before spaces were recorded searched DQN in the paper's space; it is guided when its trials
    sampled ``guide``; one created before ``algo`` was recorded searched DQN. A different space raises
    ``ValueError`` naming both, since one study must not compare trials drawn from two spaces.
    """
    from sb3_wildfire.algos.presets import SEARCH_SPACES, preset_trial  # torch and SB3, as objective's

    check_choice("preset", preset, PRESETS)
    attrs = study.user_attrs
    if "preset" not in attrs and not study.trials:
        study.set_user_attr("preset", preset)
        study.set_user_attr("guided", bool(guided))
        study.set_user_attr("algo", algo)
        if preset == "tuned" and not guided and algo in SEARCH_SPACES:
            study.enqueue_trial(preset_trial(algo), user_attrs={"preset_trial": True})
        return
    recorded = (
        attrs.get("preset", "paper"),
        bool(attrs.get("guided", any("guide" in t.params for t in study.trials))),
        attrs.get("algo", "dqn"),
    )
    if recorded != (preset, bool(guided), algo):
        raise ValueError(
            f"study {study.study_name!r} searches {_space_name(*recorded)}, this worker "
            f"{_space_name(preset, guided, algo)}: pass the study's --algo/--preset/--guided, or give a new study "
            "its own --study-name"
        )


def _space_name(preset: str, guided: bool, algo: str = "dqn") -> str:
    return f"{algo} in preset {preset!r}" + (" with guidance" if guided else "")


def check_tunable(algo: str, preset: str, guided: bool) -> str:
    """Check that ``algo`` can be searched with ``preset`` and ``guided``; return ``algo``."""
    tunable = [name for name in algo_names() if ALGORITHMS[name].sampler is not None]
    check_choice("algo", algo, tunable)
    if guided and algo != "dqn":
        raise ValueError(f"`guided` searches guided-dqn: it takes `algo` 'dqn', got {algo!r}")
    if preset == "paper" and algo != "dqn":
        raise ValueError(f"`preset` 'paper' is the paper's random search of DQN: it takes `algo` 'dqn', got {algo!r}")
    return algo


def run_worker(
    storage: optuna.storages.BaseStorage | None,
    study_name: str,
    n_trials: int,
    *,
    timesteps: int = 200_000,
    n_envs: int = _TRAIN_DEFAULTS["n_envs"].default,
    eval_episodes: int = _TRAIN_DEFAULTS["eval_episodes"].default,
    env_kwargs: dict[str, Any] | None = None,
    seed: int | None = None,
    threads: int = 1,
    guided: bool = False,
    preset: str = "tuned",
    device: str = "cpu",
    algo: str = "dqn",
) -> optuna.Study:
    """Run ``n_trials`` trials of the study as one worker; other workers may run beside it.

    ``algo`` is the algorithm searched (any of :data:`~sb3_wildfire.algos.ALGORITHMS` with a sampler), in its
    own space around its tuned preset; ``preset="paper"`` is the paper's random search of DQN; with ``guided``
    (DQN), the space includes heuristic guidance (see :func:`objective`). A new study runs the preset itself as
    its first trial (:func:`~sb3_wildfire.algos.presets.preset_trial`), so the search never ends below it. The
    study keeps the space it was created with (:func:`check_study_space`). ``device`` is each trial's learner
    device.
    """
    check_int("n_trials", n_trials, 0)
    check_int("timesteps", timesteps, 1)
    check_int("n_envs", n_envs, 1)
    check_int("eval_episodes", eval_episodes, 1)
    check_threads("threads", threads)
    check_seed("seed", seed)
    check_choice("preset", preset, PRESETS)
    check_tunable(algo, preset, guided)
    device = check_device("device", device)
    import torch

    torch.set_num_threads(threads)
    study = open_study(storage, study_name, seed=seed)
    check_study_space(study, preset, guided, algo)
    kwargs = dict(env_kwargs or {})
    study.optimize(
        lambda trial: objective(
            trial,
            timesteps=timesteps,
            n_envs=n_envs,
            eval_episodes=eval_episodes,
            env_kwargs=kwargs,
            guided=guided,
            preset=preset,
            device=device,
            algo=algo,
        ),
        n_trials=n_trials,
    )
    return study


def best_hyperparams(study: optuna.Study) -> dict[str, Any]:
    """Return the best trial's keyword arguments, ready for ``sb3-wildfire train --algo ALGO --hyperparams``.

    For a study of another algorithm than DQN these are the keyword arguments the trial trained with (its
    ``hyperparams`` user attribute: the batch size from the minibatches, the network from its shape). They
    override the study's preset (``train --preset paper`` for a paper study; the tuned preset is
    ``train``'s default). In the paper's space epsilon is fixed, so its one value is both the initial and the
    final rate; in the tuned space it is the final rate of the preset's decay. A guided study's carry
    guidance keys: train them with ``--algo guided-dqn``.
    """
    best = study.best_trial
    if "hyperparams" in best.user_attrs and study.user_attrs.get("algo", "dqn") != "dqn":
        return dict(best.user_attrs["hyperparams"])  # the keyword arguments it trained with (batch size, network)
    params = dict(best.params)
    if study.user_attrs.get("preset", "paper") == "paper":
        params["exploration_initial_eps"] = params["exploration_final_eps"]
    return params


def describe(study: optuna.Study) -> str:
    """Return a line per finished trial, best first."""
    optuna = import_optuna()
    trials = sorted(
        (t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE and t.value is not None),
        key=lambda t: float(t.value or 0.0),
        reverse=True,
    )
    lines = [f"study {study.study_name!r}: {len(trials)} finished trials"]
    for trial in trials:
        ci = trial.user_attrs.get("score_ci95", float("nan"))
        lines.append(f"  #{trial.number:<4} score {trial.value:.4f} +/- {ci:.4f}  {json.dumps(trial.params, sort_keys=True)}")
    return "\n".join(lines)
