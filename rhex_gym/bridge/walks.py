"""Walks over a track with a fixed gait, summarised per segment (``rhex-gym walk``)."""

from __future__ import annotations

import time

import gymnasium as gym

from ..world.grounds import ground_label, ground_name
from ..world.params import GRAVITY


def walk(track: str, gait: str, seed: int, env_kwargs: dict | None = None) -> dict:
    """One episode over ``track`` with the library gait ``gait``; per segment: strides,
    distance [m], time [s], energy [J], reward, speed [m/s] and cost of transport.
    ``env_kwargs``: more arguments of the env (``robot``, ``sensor``, ...)."""
    env = gym.make("rhex_gym:BipedRHex-v2", track=track, gaits=[gait], **(env_kwargs or {}))
    env.reset(seed=seed)
    robot = env.unwrapped.robot
    rows: dict[int, dict] = {}
    t0 = time.perf_counter()
    n, info, term, t_sim = 0, {}, False, 0.0
    while True:
        x0 = env.unwrapped.sim.body_x()
        _, rew, term, trunc, info = env.step(0)
        n += 1
        track_now = env.unwrapped.track
        seg = track_now.segment_index(x0)  # the segment the stride started on
        segment = track_now.segments[seg]
        r = rows.setdefault(seg, {"segment": seg, "ground": ground_label(segment),
                                  "stiffness": segment.stiffness, "strides": 0,
                                  "distance": 0.0, "time": 0.0, "energy": 0.0, "reward": 0.0})
        r["strides"] += 1
        r["distance"] += info["x"] - x0
        r["time"] += env.unwrapped.sim.time - t_sim  # a stride cut short by a fall counts less
        t_sim = env.unwrapped.sim.time
        r["energy"] += info["energy"]
        r["reward"] += rew
        if term or trunc:
            break
    wall = time.perf_counter() - t0
    weight = robot.total_mass * GRAVITY
    for r in rows.values():
        r["speed"] = r["distance"] / r["time"] if r["time"] > 0 else 0.0
        # no progress, no cost of transport (None in the JSON)
        r["cost_of_transport"] = r["energy"] / (weight * r["distance"]) \
            if r["distance"] > 0 else None
    return {"track": track, "gait": gait, "seed": seed, "strides": n, "x": info["x"],
            "fell": bool(info.get("fell")), "terminated": bool(term), "wall_s": wall,
            "segments": [rows[k] for k in sorted(rows)]}


def print_walk(out: dict) -> None:
    print(f"track {out['track']}, gait {out['gait']!r}: {out['strides']} strides to "
          f"x = {out['x']:.2f} m{' (FELL)' if out['fell'] else ''}, {out['wall_s']:.2f} s wall")
    w = max([8] + [len(r["ground"]) for r in out["segments"]])
    print(f" seg  {'ground':<{w}}  strides  speed [m/s]  CoT [-]  reward")
    for r in out["segments"]:
        cot = r["cost_of_transport"]
        print(f"{r['segment']:>4}  {r['ground']:<{w}}  {r['strides']:>7}  {r['speed']:>11.3f}"
              f"  {'-' if cot is None else f'{cot:.2f}':>7}  {r['reward']:>6.2f}")
    dist = sum(r["distance"] for r in out["segments"])
    time_s = sum(r["time"] for r in out["segments"])
    print(f"mean speed {dist / time_s if time_s > 0 else 0.0:.3f} m/s (distance over time)")


def classify_walk(track: str, gait: str | None, seed: int, table=None,
                  action=None, simulate_clocks: bool | None = None,
                  env_kwargs: dict | None = None) -> dict:
    """One walk under ``TerrainLabelObservation``: with library ``gait``, or with the
    continuous ``action`` (4 numbers in [-1, 1], ``action_mode="continuous"``) held for the
    whole walk. Per stride the true ground (``grounds.ground_name`` of the segment under the
    body at the stride's start: a library ground with some fields overridden keeps its name)
    and the label. Scored over the steady strides on grounds the table has entries for: the
    share labelled with the true ground's name; the steady strides with no label; the
    segments whose ground the table has no entry for (no label can name them: listed, and not
    scored), and the seconds the wrapper spent
    simulating table entries for the clock (``rhex_gym.bridge.clock_entries``). ``table``: a name,
    a path (checked against the env's robot) or a ``MarkerTable`` (used as it is);
    ``env_kwargs``: more arguments of the env (``robot``, ``sensor``, ...)."""
    import numpy as np

    from wrappers import TerrainLabelObservation

    kw = env_kwargs or {}
    if action is None:
        base, act = gym.make("rhex_gym:BipedRHex-v2", track=track, gaits=[gait], **kw), 0
    else:
        base = gym.make("rhex_gym:BipedRHex-v2", track=track, action_mode="continuous", **kw)
        act = np.asarray(action, dtype=np.float32)
    env = TerrainLabelObservation(base, table=table, simulate_clocks=simulate_clocks)
    env.reset(seed=seed)
    strides = []
    while True:
        x0 = env.unwrapped.sim.body_x()
        seg = env.unwrapped.track.segment_index(x0)
        truth = ground_name(env.unwrapped.track.segments[seg])
        *_, term, trunc, info = env.step(act)
        lab = info["terrain_label"]
        stride_name = (env.terrain_names[env.terrain_ids.index(lab["stride_label"])]
                       if lab["stride_label"] in env.terrain_ids else "")
        strides.append({"x": x0, "segment": seg, "truth": truth, "steady": bool(lab["steady"]),
                        "label": stride_name, "held": lab["name"]})
        if term or trunc:
            break
    steady = [s for s in strides if s["steady"]]
    known = set(env.terrain_names)
    scored = [s for s in steady if s["truth"] in known]
    right = sum(s["label"] == s["truth"] for s in scored)
    segments = env.unwrapped.track.segments
    missing = sorted({s["segment"] for s in strides if s["truth"] not in known})
    clocks = env.clock_entries
    return {"track": track, "gait": gait, "seed": seed,
            "clock": [float(x) for x in info["stride"]["gait"]], "strides": len(strides),
            "steady": len(steady), "scored": len(scored), "correct": right,
            "correct_fraction": right / len(scored) if scored else None,
            "steady_without_label": sum(s["label"] == "" for s in scored),
            "steady_not_in_table": len(steady) - len(scored),
            "grounds_not_in_table": sorted({s["truth"] for s in strides} - known),
            "segments_not_in_table": [{"segment": i, "ground": ground_label(segments[i])}
                                      for i in missing],
            "ended": "terminated" if term else "truncated",
            "clocks_simulated": clocks.clocks if clocks else 0,
            "simulation_seconds": clocks.seconds if clocks else 0.0, "per_stride": strides}
