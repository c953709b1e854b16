"""Markdown tables of every run in logs/*.jsonl: results, then settings and exact commands."""
import glob, json, os
here = os.path.dirname(os.path.abspath(__file__))
res, sett, cmds = [], [], []
KEYS = ["seed", "n_envs", "scale", "lr", "gamma", "batch", "buffer", "train_freq", "gradient_steps", "target_update",
        "eps_start", "eps_end", "eps_decay_steps", "schedule_steps", "max_fires", "max_seconds"]
for path in sorted(glob.glob(os.path.join(here, "logs", "*.jsonl")), key=os.path.getmtime):
    recs = [json.loads(l) for l in open(path)]
    a = recs[0]
    if "eps_decay_steps" not in a:  # the first two runs used --eps-fraction of --schedule-steps 1.5M
        a["eps_decay_steps"] = int(a["eps_fraction"] * a["schedule_steps"])
    ev = [r for r in recs if r["kind"] == "eval"]; sm = [r for r in recs if r["kind"] == "summary"]
    s = sm[0] if sm else None
    hit = next((e for e in ev if e["score"] >= a["target"]), None)
    best = max(ev, key=lambda e: e["score"]) if ev else None
    after = [e["score"] for e in ev if hit and e["fires"] > hit["fires"]]
    tail = [e["score"] for e in ev[-10:]]
    f = lambda e: f'{e["wall_s"]:.0f} s, {e["fires"]} fires ({e["score"]:.3f})' if e else "not reached"
    ci = lambda k: f'{s[k][0]:.3f} ± {s[k][1]:.3f}' if s and k in s else "-"
    rng = f'{min(after):.3f}–{max(after):.3f} ({sum(x < 0.9 for x in after)} of {len(after)} < 0.90)' if after else "-"
    stop = f'{s["train_wall_s"]:.0f} s, {s["fires"]} fires, {s["slot_steps"]} slot-steps' if s else "unfinished"
    name = os.path.basename(path)[:-6]
    res.append(f'| {name} | {f(hit)} | {f(best)} | {rng} | {(sum(tail)/len(tail)) if tail else float("nan"):.3f} | {stop} | {ci("hit_final")} | {ci("last_final")} |')
    sett.append(f'| {name} | ' + " | ".join(str(a[k]) for k in KEYS) + " |")
    cmds.append("python recipe.py " + " ".join(a["argv"][1:]))
print("| run | first 200-fire eval >= 0.90 (wall, fires, score) | best eval | evals after the hit: min–max (how many < 0.90) | mean of last 10 evals | stopped at | hit model, 500 fires (95% CI) | last model, 500 fires (95% CI) |")
print("|---|---|---|---|---|---|---|---|")
print("\n".join(res))
print()
print("| run | " + " | ".join(KEYS) + " |")
print("|---|" + "---|" * len(KEYS))
print("\n".join(sett))
print()
print("Exact commands (run from this folder with OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 and /work/main/.venv/bin/python):")
print()
print("```")
print("\n".join(cmds))
print("```")
