"""A probe: can a per-ground model of the stride flag grounds outside the eight, under
stochastic clocks?

    python experiments/studies/unknown_residual.py --cache DIR [--ood-episodes 100]
        [--train 300000] [--epochs 12] [--seed 0] [--json FILE]

DIR is the cache of ``rhex-gym build-clock-model --cache DIR`` (its training and validation
episodes). A net predicts, for a given ground, the stride's pooled channels (20 phase bins of
the hip-angle and hip-speed errors and torques, ``clock_model.pool_bins``) after the first
bin, from this stride's clock, the previous clock and the first bin (the state the stride
starts from), as a Gaussian of its own mean and variance per output (trained by negative
log-likelihood with torch on the true ground). A stride's score is the lowest mean negative
log-likelihood over the eight grounds; a threshold at a quantile of the validation strides'
scores (3rd stride on a ground on) flags the strides above it. The grounds outside: uniform
tracks of 100000 and 3000 N/m (``unknown_ground.py``), walked by the policies of the
training episodes (``clock_model_data.draw_episode``). Also the mean score over 8
consecutive counted strides of an episode (a ground lasts metres). The net trains on strides
from the 2nd on a ground (the first straddles the change). Not shipped as a detector: it is the
measurement of whether one would work.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from rhex_gym.bridge.clock_model_data import LAST_SEGMENT, draw_episode, simulate_episode  # noqa: E402
from rhex_gym.results_io import check_writable, machine, write_json_atomic  # noqa: E402
from rhex_gym.world.grounds import GROUNDS  # noqa: E402
from wrappers.core.clock_model import pool_bins  # noqa: E402

NAMES = list(GROUNDS)
POOL = 2  # 40 stored bins -> 20
OOD = {"k100000": 100000.0, "k3000": 3000.0}  # [N/m]
QUANTILES = (0.99, 0.995, 0.999)
RUN = 8  # strides of the running mean


def ood_episodes(stiffness: float, n: int, seed: int) -> dict[str, np.ndarray]:
    """n episodes on a uniform track of ``stiffness`` [N/m], the training episodes' policies."""
    rng = np.random.default_rng(seed)
    eps = []
    for i in range(n):
        spec = draw_episode(rng, NAMES, seed * 1000 + i)
        spec["segments"] = [({"stiffness": stiffness}, LAST_SEGMENT)]
        e = simulate_episode(spec)
        e["episode"] = np.full(len(e["ground"]), i)
        eps.append(e)
    return {k: np.concatenate([e[k] for e in eps]) for k in eps[0]}


def inputs_outputs(d: dict) -> tuple[np.ndarray, np.ndarray]:
    """(clock, previous clock, first pooled bin) -> the other pooled bins, per stride."""
    b = pool_bins(d["binned"].astype(np.float64), POOL)
    x = np.concatenate([d["clock"], d["prev_clock"], b[:, 0]], axis=1)
    return x.astype(np.float32), b[:, 1:].reshape(len(b), -1).astype(np.float32)


def running_mean(score: np.ndarray, episode: np.ndarray) -> np.ndarray:
    out = [np.convolve(score[episode == e], np.ones(RUN) / RUN, "valid")
           for e in np.unique(episode) if np.count_nonzero(episode == e) >= RUN]
    return np.concatenate(out) if out else np.zeros(0)


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--cache", type=Path, required=True,
                   help="the build-clock-model cache (clock_data_v1_seed*_n*.npz)")
    p.add_argument("--ood-episodes", type=int, default=100, help="episodes per outside ground")
    p.add_argument("--train", type=int, default=300000, help="training strides drawn [-]")
    p.add_argument("--epochs", type=int, default=12, help="training epochs")
    p.add_argument("--seed", type=int, default=0, help="seed of the draw and the net")
    p.add_argument("--json", type=Path, default=None, help="write the figures here")
    a = p.parse_args(argv)
    if a.ood_episodes < 1 or a.train < 1000 or a.epochs < 1:
        p.error(f"--ood-episodes >= 1 ({a.ood_episodes}), --train >= 1000 ({a.train}), "
                f"--epochs >= 1 ({a.epochs})")
    def by_size(pattern: str) -> list[Path]:  # the largest cache last (n parsed, not sorted)
        return sorted(a.cache.glob(pattern), key=lambda f: int(f.stem.rsplit("_n", 1)[1]))

    train_file = by_size("clock_data_v1_seed1_n*.npz")
    val_file = by_size("clock_data_v1_seed1001_n*.npz")
    if not train_file or not val_file:
        p.error(f"--cache {a.cache}: no clock_data_v1_seed1_n*.npz and seed1001 files there "
                "(rhex-gym build-clock-model --cache DIR writes them)")
    if a.json:
        check_writable(a.json)
    import torch

    torch.set_num_threads(1)
    torch.manual_seed(a.seed)
    t0 = time.time()
    ood = {name: ood_episodes(k, a.ood_episodes, 71 + i)
           for i, (name, k) in enumerate(OOD.items())}
    tr = np.load(train_file[-1])
    keep = np.flatnonzero((tr["on_ground"] >= 2) & (tr["ground"] >= 0))
    rng = np.random.default_rng(a.seed)
    keep = np.sort(rng.choice(keep, min(a.train, len(keep)), replace=False))
    x, y = inputs_outputs({k: tr[k][keep] for k in ("binned", "clock", "prev_clock")})
    g = torch.tensor(tr["ground"][keep].astype(np.int64))
    va = np.load(val_file[-1])
    vk = np.flatnonzero((va["on_ground"] >= 3) & (va["ground"] >= 0))
    val = {k: va[k][vk] for k in ("binned", "clock", "prev_clock", "ground", "episode")}
    xm, xs, ym, ys = x.mean(0), x.std(0) + 1e-9, y.mean(0), y.std(0) + 1e-9
    n_g, n_y = len(NAMES), y.shape[1]
    net = torch.nn.Sequential(torch.nn.Linear(x.shape[1] + n_g, 256), torch.nn.ReLU(),
                              torch.nn.Linear(256, 256), torch.nn.ReLU(),
                              torch.nn.Linear(256, 2 * n_y))
    big_x, big_y = torch.tensor((x - xm) / xs), torch.tensor((y - ym) / ys)
    eye = torch.eye(n_g)
    opt = torch.optim.AdamW(net.parameters(), 1e-3)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, 2e-3,
                                                total_steps=a.epochs * (len(x) // 512 + 1))

    def nll(out, target):
        mu, logv = out[:, :n_y], out[:, n_y:].clamp(-12, 6)
        return 0.5 * ((mu - target) ** 2 * torch.exp(-logv) + logv)

    for epoch in range(a.epochs):
        perm, total = torch.randperm(len(x)), 0.0
        for i in range(0, len(x), 512):
            j = perm[i:i + 512]
            loss = nll(net(torch.cat([big_x[j], eye[g[j]]], 1)), big_y[j]).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(j)
        print(f"epoch {epoch}: NLL {total / len(x):.4f} ({time.time() - t0:.0f} s)", flush=True)

    def scores(d):
        xx, yy = inputs_outputs(d)
        tx, ty = torch.tensor((xx - xm) / xs), torch.tensor((yy - ym) / ys)
        out = np.empty((len(xx), n_g))
        with torch.no_grad():
            for k in range(n_g):
                out[:, k] = nll(net(torch.cat([tx, eye[torch.full((len(xx),), k)]], 1)),
                                ty).mean(1).numpy()
        return out

    sv = scores(val)
    inside, inside_run = sv.min(1), running_mean(sv.min(1), val["episode"])
    result = {"validation_strides": len(inside),
              "validation_best_is_true_ground": float((sv.argmin(1) == val["ground"]).mean()),
              "inside_median_score": float(np.median(inside)), "outside": {}}
    for name, d in ood.items():
        m = d["on_ground"] >= 3
        so = scores({k: v[m] for k, v in d.items()})
        s, s_run = so.min(1), running_mean(so.min(1), d["episode"][m])
        result["outside"][name] = {
            "strides": int(m.sum()), "median_score": float(np.median(s)),
            "nearest": {NAMES[k]: int(c) for k, c in enumerate(np.bincount(so.argmin(1),
                                                                           minlength=n_g))},
            "flagged": {str(q): float((s > np.quantile(inside, q)).mean()) for q in QUANTILES},
            f"flagged_mean_of_{RUN}": {str(q): float((s_run > np.quantile(inside_run, q)).mean())
                                       for q in QUANTILES}}
        r = result["outside"][name]
        print(f"{name}: median score {r['median_score']:.3f} (inside "
              f"{result['inside_median_score']:.3f}); flagged at the inside 99/99.5/99.9% "
              f"quantiles: " + " / ".join(f"{100 * v:.1f}%" for v in r["flagged"].values())
              + f"; mean of {RUN}: " + " / ".join(
                  f"{100 * v:.1f}%" for v in r[f"flagged_mean_of_{RUN}"].values()), flush=True)
    result.update({"train_strides": len(x), "epochs": a.epochs, "seed": a.seed,
                   "ood_episodes": a.ood_episodes, "wall_s": time.time() - t0,
                   "machine": machine()})
    if a.json:
        write_json_atomic(a.json, result)
    return result


if __name__ == "__main__":
    main()
