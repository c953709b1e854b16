"""The callbacks, read back from TensorBoard's own event files."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from stable_baselines3 import DQN
from stable_baselines3.common.callbacks import BaseCallback
from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

from sb3_wildfire import make_vec_env
from sb3_wildfire.callbacks import METRIC_TAGS, RenderEpisodeCallback, WildfireEvalCallback, WildfireMetricsCallback

TINY = {"grid_size": 8, "max_cycles": 60}
#: Over the tuned preset, for runs whose records are tested, not their learning (its 512-256 network on batches of
#: 512 is most of a short run's time)
SMALL_LEARNER = {"batch_size": 64, "policy_kwargs": {"net_arch": [64]}}
pytestmark = pytest.mark.filterwarnings("ignore:`max_cycles`")


class FireCounter(BaseCallback):
    """Counts finished fires independently, and the steps on which several ended at once."""

    def __init__(self) -> None:
        super().__init__()
        self.scores: list[float] = []
        self.crowded_steps = 0

    def _on_step(self) -> bool:
        ended = np.flatnonzero(self.locals["dones"][::5])
        self.scores.extend(self.locals["infos"][forest * 5]["score"] for forest in ended)
        self.crowded_steps += int(ended.size >= 2)
        return True


def accumulator(folder):
    (events,) = list(folder.rglob("events.out.tfevents.*"))
    acc = EventAccumulator(str(events.parent), size_guidance={"scalars": 0, "images": 0})
    acc.Reload()
    return acc


def model_on(tmp_path, n_envs=6):
    return DQN(
        "MlpPolicy",
        make_vec_env(n_envs=n_envs, seed=0, **TINY),
        seed=0,
        learning_starts=10_000,
        buffer_size=2_000,
        tensorboard_log=str(tmp_path),
        device="cpu",
    )


def test_metrics_one_point_per_fire(tmp_path):
    model = model_on(tmp_path)
    counter = FireCounter()
    model.learn(6_000, callback=[WildfireMetricsCallback(), counter])
    assert counter.crowded_steps > 0  # several fires ended between two logger dumps
    acc = accumulator(tmp_path)
    assert set(METRIC_TAGS) <= set(acc.Tags()["scalars"])
    # one x axis, the timestep, for every tag; the fire count is a tag of its own, one point per fire
    steps = [e.step for e in acc.Scalars("wildfire/fires")]
    assert [e.value for e in acc.Scalars("wildfire/fires")] == list(range(1, len(counter.scores) + 1))
    assert steps == sorted(steps) and steps[-1] <= 6_000 and len(set(steps)) < len(steps)  # fires ending together
    for tag in METRIC_TAGS:
        assert [e.step for e in acc.Scalars(tag)] == steps, tag
    assert max(e.step for e in acc.Scalars("rollout/exploration_rate")) >= steps[-1] - 60  # SB3's tags, same axis
    assert "wildfire/score_mean" not in acc.Tags()["scalars"]  # console only
    np.testing.assert_allclose([e.value for e in acc.Scalars("wildfire/score")], counter.scores, rtol=1e-6)
    burned = [e.value for e in acc.Scalars("wildfire/burned_fraction")]
    np.testing.assert_allclose(burned, 1 - np.array(counter.scores), rtol=1e-5, atol=1e-6)
    lengths = [e.value for e in acc.Scalars("wildfire/episode_length")]
    assert all(1 <= length <= 60 for length in lengths)
    # the team return is the sum of the three component sums
    team = np.array([e.value for e in acc.Scalars("wildfire/team_return")])
    parts = sum(np.array([e.value for e in acc.Scalars(f"wildfire/reward_{c}")]) for c in ("clean", "temperature", "help"))
    np.testing.assert_allclose(team, parts, rtol=1e-4, atol=1e-4)


def test_metrics_without_tensorboard_warns_or_uses_its_folder(tmp_path):
    model = DQN("MlpPolicy", make_vec_env(n_envs=1, seed=0, **TINY), seed=0, learning_starts=10_000, buffer_size=1_000)
    with pytest.warns(UserWarning, match="tensorboard_log"):
        model.learn(300, callback=WildfireMetricsCallback())
    model.learn(500, callback=WildfireMetricsCallback(log_dir=str(tmp_path / "tb")))
    assert "wildfire/score" in accumulator(tmp_path / "tb").Tags()["scalars"]


def test_eval_callback_logs_and_keeps_the_best(tmp_path):
    model = model_on(tmp_path, n_envs=2)
    callback = WildfireEvalCallback(
        env_kwargs=TINY, n_eval_episodes=6, eval_freq=50, best_model_save_path=str(tmp_path / "best")
    )
    model.learn(2_000, callback=callback)
    assert len(callback.history) == 2_000 // 10 // 50
    assert (tmp_path / "best" / "best_model.zip").is_file()
    saved = np.load(tmp_path / "best" / "evaluations.npz")
    assert saved["score_mean"].shape == (4,) and np.all((0 <= saved["score_mean"]) & (saved["score_mean"] <= 1))
    assert callback.best_mean_score == saved["score_mean"].max()
    # SB3's EvalCallback layout: timesteps, and one row per evaluation, one column per fire
    assert saved["timesteps"].tolist() == [500, 1000, 1500, 2000]
    assert saved["results"].shape == (4, 6) and saved["ep_lengths"].shape == (4, 6)
    assert saved["ep_lengths"].dtype.kind == "i" and np.all((1 <= saved["ep_lengths"]) & (saved["ep_lengths"] <= 60))
    np.testing.assert_allclose(saved["ep_lengths"].mean(axis=1), saved["episode_length"])
    acc = accumulator(tmp_path)
    assert len(acc.Scalars("eval/score_mean")) == 4
    mean_rewards = [e.value for e in acc.Scalars("eval/mean_reward")]
    np.testing.assert_allclose(mean_rewards, saved["results"].mean(axis=1), rtol=1e-5)
    assert len(acc.Scalars("eval/mean_ep_length")) == 4


def test_evaluations_of_an_older_file_go_on_in_the_new_layout(tmp_path):
    """A resumed run's evaluations.npz from before the per-fire arrays: its rows are kept, padded."""
    (tmp_path / "best").mkdir()
    old = {"timesteps": np.array([500]), "fires_trained": np.array([9]), "score_mean": np.array([0.5])}
    np.savez(tmp_path / "best" / "evaluations.npz", **old)
    model = model_on(tmp_path, n_envs=2)
    callback = WildfireEvalCallback(
        env_kwargs=TINY, n_eval_episodes=3, eval_freq=50, best_model_save_path=str(tmp_path / "best")
    )
    model.num_timesteps = 500  # resumed where the old file's record was made (later records would be set aside)
    model.learn(500, callback=callback, reset_num_timesteps=False)
    saved = np.load(tmp_path / "best" / "evaluations.npz")
    assert saved["timesteps"].tolist() == [500, 1000] and saved["score_mean"][0] == 0.5
    assert saved["results"].shape == (2, 3) and np.isnan(saved["results"][0]).all() and not np.isnan(saved["results"][1]).any()


def test_eval_callback_can_stop_training(tmp_path):
    model = model_on(tmp_path, n_envs=2)
    callback = WildfireEvalCallback(env_kwargs=TINY, n_eval_episodes=4, eval_freq=20, stop_score=0.0, verbose=0)
    model.learn(5_000, callback=callback)
    assert model.num_timesteps == 200 and len(callback.history) == 1


def test_eval_callback_validates():
    with pytest.raises(ValueError, match="eval_freq"):
        WildfireEvalCallback(eval_freq=0)
    with pytest.raises(ValueError, match="either"):
        WildfireEvalCallback(eval_env=make_vec_env(), env_kwargs=TINY)


def test_render_callback_logs_an_image(tmp_path):
    model = model_on(tmp_path, n_envs=1)
    model.learn(200, callback=RenderEpisodeCallback(render_freq=20, env_kwargs=TINY, n_frames=4))
    acc = accumulator(tmp_path)
    assert "render/episode" in acc.Tags()["images"]
    image = acc.Images("render/episode")[0]
    assert image.width > 0 and image.height > 0
    assert "render/score" in acc.Tags()["scalars"]


def test_render_callback_names_the_missing_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "PIL", None)
    with pytest.raises(ImportError, match=r"needs Pillow"):
        RenderEpisodeCallback()
    monkeypatch.setitem(sys.modules, "moviepy", None)
    with pytest.raises(ImportError, match=r"video` extra"):
        RenderEpisodeCallback(mode="video")
    with pytest.raises(ValueError, match="mode"):
        RenderEpisodeCallback(mode="gif")


def test_rl_zoo3_plots_read_our_evaluations(tmp_path, monkeypatch, capsys):
    """rl-zoo3's own all_plots script reads an evaluations.npz of a run, in rl-zoo3's folder layout.

    The script's function runs in this process, as ``python -m rl_zoo3.plots.all_plots`` would run it.
    """
    import shutil

    pytest.importorskip("seaborn")
    pytest.importorskip("pytablewriter")
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib import pyplot as plt
    from rl_zoo3.plots.all_plots import all_plots

    from tests.conftest import tiny_run

    _, run_dir = tiny_run(tmp_path / "runs", total_timesteps=400, eval_freq=100, eval_episodes=3)
    logs = tmp_path / "logs" / "dqn" / "Wildfire-v0_1"
    logs.mkdir(parents=True)
    shutil.copy(run_dir / "eval" / "evaluations.npz", logs / "evaluations.npz")
    monkeypatch.chdir(tmp_path)
    argv = ["all_plots", "-a", "dqn", "-e", "Wildfire-v0", "-f", "logs", "--no-display", "-o", "table"]
    monkeypatch.setattr(sys, "argv", argv)
    capsys.readouterr()
    try:
        all_plots()
    finally:
        plt.close("all")
    assert "Wildfire-v0" in capsys.readouterr().out and (tmp_path / "table.pkl").is_file()


def hparams_of(folder):
    """Return the HParams plugin's session start info of the TensorBoard run in ``folder``, and how many were written."""
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader
    from tensorboard.plugins.hparams import plugin_data_pb2

    written = [
        value.metadata.plugin_data.content
        for events in sorted(folder.rglob("events.out.tfevents.*"))
        for event in EventFileLoader(str(events)).Load()
        for value in event.summary.value
        if value.tag == "_hparams_/session_start_info"
    ]
    assert written, "no HParams entry"
    return plugin_data_pb2.HParamsPluginData.FromString(written[-1]).session_start_info.hparams, len(written)


@pytest.mark.parametrize("algo", ["dqn", "ppo"])
def test_hparams_fps_and_exploration_without_console_dumps(tmp_path, algo):
    """With no logger dump at all (log_interval=None), each step that ends fires has time/fps and the exploration tag."""
    from stable_baselines3 import PPO
    from tensorboard.plugins.hparams import plugin_data_pb2

    from sb3_wildfire.callbacks import HPARAM_METRICS, WildfireHParamsCallback

    env = make_vec_env(n_envs=1, seed=0, **TINY)
    if algo == "dqn":
        kwargs = {"learning_starts": 100, "buffer_size": 1_000, "exploration_fraction": 1.0}
        model = DQN("MlpPolicy", env, seed=0, tensorboard_log=str(tmp_path), device="cpu", **kwargs)
    else:
        model = PPO(
            "MlpPolicy", env, seed=0, n_steps=64, batch_size=64, n_epochs=1, tensorboard_log=str(tmp_path), device="cpu"
        )
    model.learn(600, callback=[WildfireMetricsCallback(), WildfireHParamsCallback()], log_interval=None)
    acc = accumulator(tmp_path)
    fire_steps = sorted({e.step for e in acc.Scalars("wildfire/fires")})
    assert len(fire_steps) >= 3
    fps = acc.Scalars("time/fps")
    assert [e.step for e in fps] == fire_steps and all(e.value > 0 for e in fps)
    tag = "rollout/exploration_rate" if algo == "dqn" else "rollout/entropy"
    other = "rollout/entropy" if algo == "dqn" else "rollout/exploration_rate"
    assert other not in acc.Tags()["scalars"]
    points = acc.Scalars(tag)
    assert [e.step for e in points] == fire_steps
    values = np.array([e.value for e in points])
    if algo == "dqn":  # epsilon decays linearly over the whole run from 1 to 0.05, set before a step's 5 timesteps count
        np.testing.assert_allclose(values, 1 - 0.95 * (np.array(fire_steps) - 5) / 600, atol=1e-6)
    else:  # 8 actions: an untrained policy is near uniform, its entropy near log(8) (-log pi(a|s) estimates it)
        np.testing.assert_allclose(values, np.log(8), atol=0.01)
    hparams, n_written = hparams_of(tmp_path)
    assert n_written == 1
    assert hparams["algo"].string_value == algo and hparams["n_envs"].number_value == 5
    if algo == "dqn":
        assert hparams["exploration_fraction"].number_value == 1.0
        assert hparams["train_freq"].string_value == '[4, "step"]'
    else:
        assert hparams["clip_range"].string_value == "FloatSchedule(ConstantSchedule(val=0.2))"
    experiment = plugin_data_pb2.HParamsPluginData.FromString(
        acc.PluginTagToContent("hparams")["_hparams_/experiment"]
    ).experiment
    assert [metric.name.tag for metric in experiment.metric_infos] == list(HPARAM_METRICS)


def test_hparams_flatten_nested_values():
    import torch

    from sb3_wildfire.callbacks.hparams import flatten_hparams

    flat = flatten_hparams(
        {
            "policy_kwargs": {
                "net_arch": [64, 64],
                "activation_fn": torch.nn.ReLU,
                "optimizer_class": {"class": "torch.optim.Adam"},
            },
            "gamma": np.float32(0.5),
            "target_kl": None,
            "normalize": True,
        }
    )
    assert flat == {
        "policy_kwargs.net_arch": "[64, 64]",
        "policy_kwargs.activation_fn": "torch.nn.modules.activation.ReLU",
        "policy_kwargs.optimizer_class": "torch.optim.Adam",
        "gamma": 0.5,
        "target_kl": None,
        "normalize": True,
    }
    with pytest.raises(ValueError, match="`metrics` must be a non-empty sequence"):
        from sb3_wildfire.callbacks import WildfireHParamsCallback

        WildfireHParamsCallback(metrics=())


def test_train_records_hparams_once_and_training_seconds_over_a_resume(tmp_path):
    from sb3_wildfire.runs import load_evaluations
    from sb3_wildfire.runs.train import resume, train

    common = {"threads": 1, "verbose": 0}
    _, run_dir = train(
        n_envs=1, total_timesteps=400, env_kwargs=TINY, output=tmp_path, checkpoint_freq=200, eval_freq=200,
        eval_episodes=2, hyperparams={"buffer_size": 1_000, "learning_starts": 100, **SMALL_LEARNER}, **common,
    )  # fmt: skip
    resume(run_dir, total_timesteps=800, **common)
    hparams, n_written = hparams_of(run_dir / "tb")
    assert n_written == 1  # the resume continues the TensorBoard run, which has its entry
    assert hparams["algo"].string_value == "dqn" and hparams["preset"].string_value == "tuned"
    assert hparams["env.grid_size"].number_value == 8 and hparams["total_timesteps"].number_value == 400
    history = load_evaluations(run_dir / "eval" / "evaluations.npz")
    assert [record["timesteps"] for record in history] == [200, 400, 600, 800]
    seconds = [record["train_seconds"] for record in history]
    assert seconds == sorted(seconds) and seconds[2] > history[2]["wall_clock_s"]  # goes on from the first part
    np.testing.assert_allclose(seconds[2] - history[2]["wall_clock_s"], seconds[1])
