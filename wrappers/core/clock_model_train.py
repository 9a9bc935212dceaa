"""Training the clock model (``wrappers.core.clock_model``) with torch, and fitting its filter.

``train_net`` fits the per-stride MLP with torch (Adam, cross-entropy, cosine learning-rate
decay, minibatches) on strides simulated by ``rhex_gym.bridge.clock_model_data``; ``fit_filter``
chooses the filter's switching probability and tempering on held-out *validation* episodes
(the accuracy from the 3rd stride on each ground), and the unknown threshold as a low
quantile of the filtered top posterior there. torch is imported only here.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from .clock_model import ClockModel, feature_vector, filter_sequence


def dataset_features(data: dict[str, np.ndarray], pool: int) -> np.ndarray:
    """The net's input (N, F) of simulated strides (``clock_model_data.simulate_dataset``)."""
    return feature_vector(data["binned"], data["clock"].astype(np.float64),
                          data["prev_clock"].astype(np.float64), pool).astype(np.float32)


def train_net(x: np.ndarray, y: np.ndarray, n_classes: int, hidden: tuple[int, ...] = (256, 256),
              epochs: int = 40, batch: int = 512, lr: float = 2e-3, weight_decay: float = 1e-5,
              seed: int = 0, x_val: np.ndarray | None = None, y_val: np.ndarray | None = None,
              threads: int = 1, log=print) -> tuple[list, np.ndarray, np.ndarray, dict]:
    """Fit an MLP (ReLU) to strides x (N, F), labels y (N,): ([(W (in, out), b)], feature mean,
    std, history). torch's Adam with cosine decay; the validation accuracy per epoch in the
    history."""
    import torch

    torch.manual_seed(seed)
    torch.set_num_threads(threads)
    mean = x.mean(axis=0).astype(np.float64)
    std = x.std(axis=0).astype(np.float64) + 1e-6
    xt = torch.from_numpy(((x - mean) / std).astype(np.float32))
    yt = torch.from_numpy(np.asarray(y, np.int64))
    dims = [x.shape[1], *hidden, n_classes]
    layers: list[torch.nn.Module] = []
    for i in range(len(dims) - 1):
        layers.append(torch.nn.Linear(dims[i], dims[i + 1]))
        if i < len(dims) - 2:
            layers.append(torch.nn.ReLU())
    net = torch.nn.Sequential(*layers)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=weight_decay)
    steps = epochs * math.ceil(len(xt) / batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps,
                                                pct_start=0.1)
    loss_fn = torch.nn.CrossEntropyLoss()
    gen = torch.Generator().manual_seed(seed)
    history: dict[str, list] = {"loss": [], "val_accuracy": []}
    xv = None if x_val is None else torch.from_numpy(((x_val - mean) / std).astype(np.float32))
    start = time.perf_counter()
    for epoch in range(epochs):
        net.train()
        perm = torch.randperm(len(xt), generator=gen)
        total = 0.0
        for i in range(0, len(xt), batch):
            idx = perm[i:i + batch]
            opt.zero_grad()
            loss = loss_fn(net(xt[idx]), yt[idx])
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(idx)
        history["loss"].append(total / len(xt))
        if xv is not None:
            net.eval()
            with torch.no_grad():
                acc = float((net(xv).argmax(1).numpy() == y_val).mean())
            history["val_accuracy"].append(acc)
        if log and (epoch % 5 == 4 or epoch == epochs - 1):
            log(f"  epoch {epoch + 1}/{epochs}: loss {history['loss'][-1]:.4f}"
                + (f", val per stride {history['val_accuracy'][-1]:.4f}" if xv is not None
                   else "") + f" ({time.perf_counter() - start:.0f} s)")
    weights = [(m.weight.detach().numpy().T.astype(np.float64).copy(),
                m.bias.detach().numpy().astype(np.float64).copy())
               for m in net if isinstance(m, torch.nn.Linear)]
    history["seconds"] = time.perf_counter() - start
    return weights, mean, std, history


def episode_log_proba(model: ClockModel, data: dict[str, np.ndarray]) -> list[tuple]:
    """Per episode (log posteriors (T, G), truth (T,), on_ground (T,)) of simulated strides."""
    lp = model.log_proba(dataset_features(data, model.pool).astype(np.float64))
    out = []
    ep = data["episode"]
    cuts = np.flatnonzero(np.diff(ep)) + 1
    for rows in np.split(np.arange(len(ep)), cuts):
        out.append((lp[rows], data["ground"][rows], data["on_ground"][rows]))
    return out


def filtered_accuracy(episodes: list[tuple], switch: float, beta: float, floor: float,
                      from_stride: int = 3) -> tuple[float, np.ndarray]:
    """Share of strides (from the ``from_stride``-th on each ground) whose filtered top ground
    is the truth; and the filtered top posterior of those strides."""
    right, tops = [], []
    for lp, truth, on in episodes:
        post = filter_sequence(lp, switch, beta, floor)
        keep = on >= from_stride
        right.append(post.argmax(1)[keep] == truth[keep])
        tops.append(post.max(1)[keep])
    return float(np.concatenate(right).mean()), np.concatenate(tops)


def fit_filter(model: ClockModel, val: dict[str, np.ndarray],
               switches=(0.01, 0.03, 0.05, 0.1, 0.2), betas=(0.3, 0.5, 0.7, 1.0),
               floor: float = 1e-3, unknown_quantile: float = 0.002, log=print
               ) -> dict[str, Any]:
    """Choose (switch, beta) by the filtered accuracy on validation episodes and set the
    unknown threshold to the ``unknown_quantile`` of the filtered top posterior there (so
    that about that share of in-range strides is called unknown). Writes them into the
    model's metadata; returns the grid."""
    eps = episode_log_proba(model, val)
    grid = []
    for s in switches:
        for b in betas:
            acc, _ = filtered_accuracy(eps, s, b, floor)
            grid.append({"switch": s, "beta": b, "accuracy": acc})
    best = max(grid, key=lambda r: (r["accuracy"], -r["switch"]))
    _, tops = filtered_accuracy(eps, best["switch"], best["beta"], floor)
    thr = float(np.quantile(tops, unknown_quantile))
    per_stride = float(np.mean(np.concatenate([lp.argmax(1) == t for lp, t, _ in eps])))
    model.metadata.update({"switch": best["switch"], "beta": best["beta"], "floor": floor,
                           "unknown_threshold": thr})
    if log:
        log(f"  filter: switch {best['switch']}, beta {best['beta']}: validation "
            f"{100 * best['accuracy']:.2f}% from the 3rd stride on a ground (per stride "
            f"{100 * per_stride:.2f}%); unknown below p = {thr:.3f}")
    return {"grid": grid, "best": best, "per_stride": per_stride,
            "unknown_threshold": thr}
