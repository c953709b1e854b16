"""Score, fire length and per-drone return (and its components) of saved models, greedy, 200 fires."""
import sys, numpy as np, torch
torch.set_num_threads(1)
sys.path.insert(0, __import__("os").path.dirname(__file__))
import recipe  # noqa: F401  (the feature extractor class for unpickling)
from stable_baselines3 import DQN
from sb3_wildfire.config import WildfireConfig
from sb3_wildfire.simulator import WildfireSimulator
for path in sys.argv[1:]:
    m = DQN.load(path, device="cpu"); n = 200
    sim = WildfireSimulator(n, WildfireConfig(), np.random.default_rng(4242)); obs = sim.reset()
    open_ = np.ones(n, bool); ret = np.zeros((n, 3)); score = np.zeros(n); length = np.zeros(n)
    with torch.no_grad():
        while open_.any():
            a = m.q_net(torch.as_tensor(obs.reshape(-1, 15))).argmax(1).numpy().reshape(n, 5)
            r = sim.step(a)
            ret[open_] += r.reward_components[open_].mean(1)
            done = (r.terminated | r.truncated) & open_
            score[done] = r.scores[done]; length[done] = r.lengths[done]; open_ &= ~done; obs = r.observations
    print(path, "score %.3f len %.1f return/drone %.2f (clean %.2f temp %.2f help %.2f)" % (score.mean(), length.mean(), ret.sum(1).mean(), *ret.mean(0)))
