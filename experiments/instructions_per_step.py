"""Instructions per step of the vector env at N = 1 and of the single env (valgrind's
callgrind: needs valgrind on the PATH; takes several minutes).

valgrind's callgrind counts them: a count, unlike a timing, does not move with the machine's
load.

    python experiments/instructions_per_step.py [--steps 100] [--action-mode discrete|continuous]
        [--traces]

Each env walks the mixed track (``default`` gait, or a uniform random clock in [-0.6, 0.6]^4
every stride); with ``--traces`` the vector env gives stride traces, as the single env always
does (the label wrappers' path). A step's count is (count of 2 x steps - count of steps) /
steps, so imports and set-up cancel. Needs ``valgrind`` on the PATH; takes a few minutes.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys

ENV_ID = "rhex_gym:BipedRHex-v2"


def walk(kind: str, mode: str, steps: int, traces: bool = False) -> None:
    """The counted program: one env of ``kind`` ("vector" or "single"), ``steps`` steps after
    one warm-up step."""
    import gymnasium as gym
    import numpy as np

    import rhex_gym  # noqa: F401
    from rhex_gym.world.track import resolve_track

    segs = list(resolve_track("mixed").segments)
    rng = np.random.default_rng(0)
    if kind == "vector":
        env = gym.make_vec(ENV_ID, num_envs=1, vectorization_mode="vector_entry_point",
                           tracks=[segs], action_mode=mode, traces=traces)
    else:
        env = gym.make(ENV_ID, track=segs, action_mode=mode)
    env.reset(seed=0)

    def action():
        if mode == "discrete":
            return np.array([1]) if kind == "vector" else 1
        a = rng.uniform(-0.6, 0.6, 4).astype(np.float32)
        return a[None] if kind == "vector" else a

    env.step(action())
    for _ in range(steps):
        out = env.step(action())
        if kind == "single" and (out[2] or out[3]):
            env.reset()


def count(kind: str, mode: str, steps: int, traces: bool = False) -> int:
    """Instructions callgrind collects for ``walk(kind, mode, steps, traces)`` in a child
    process."""
    cmd = ["valgrind", "--tool=callgrind", "--callgrind-out-file=/dev/null", sys.executable,
           __file__, "--child", kind, mode, str(steps), str(int(traces))]
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, check=True)
    m = re.search(r"Collected : (\d+)", out.stderr)
    if m is None:
        raise RuntimeError(f"callgrind printed no count for {kind} {mode}:\n{out.stderr[-2000:]}")
    return int(m.group(1))


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=" ".join(__doc__.split("\n\n")[0].split()),
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--steps", type=int, default=100, help="steps counted (the difference of "
                   "runs of 2 x steps and steps)")
    p.add_argument("--action-mode", choices=["discrete", "continuous"], default="discrete",
                   help="discrete: the default gait held; continuous: a new clock every stride")
    p.add_argument("--traces", action="store_true",
                   help="the vector env gives stride traces too (the single env always does)")
    p.add_argument("--child", nargs=4, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.child:
        walk(args.child[0], args.child[1], int(args.child[2]), bool(int(args.child[3])))
        return {}
    if args.steps < 1:
        p.error(f"--steps must be at least 1, got {args.steps}")
    if shutil.which("valgrind") is None:
        p.error("valgrind is not on the PATH (Debian: apt install valgrind)")
    per_step = {}
    for kind in ("vector", "single"):
        n1, n2 = (count(kind, args.action_mode, s, args.traces)
                  for s in (args.steps, 2 * args.steps))
        per_step[kind] = (n2 - n1) / args.steps
        what = " with traces" if args.traces and kind == "vector" else ""
        print(f"{kind} env (N = 1){what}, {args.action_mode}: {per_step[kind] / 1e6:.2f} "
              f"million instructions per step", flush=True)
    print(f"vector / single: {per_step['vector'] / per_step['single']:.3f}")
    return per_step


if __name__ == "__main__":
    main()
