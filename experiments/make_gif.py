"""The README's animation: the robot crossing firm ground, sand and ice, with its label.

    python experiments/make_gif.py [--out results/walk.gif] [--gait fast] [--seconds 14]

Frames come from inside each stride (``render_mode="rgb_array_list"``, 25 per simulated
second); every second one is kept and the GIF plays them at 12.5 per second, so it runs at
true speed. The terrain-label wrapper puts the classifier's label in the overlay.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym  # noqa: E402

import rhex_gym  # noqa: E402,F401
from rhex_gym.world.grounds import GROUNDS  # noqa: E402
from wrappers import TerrainLabelObservation  # noqa: E402

TRACK = [{"length": 2.2, **GROUNDS["k30000"]}, {"length": 2.0, **GROUNDS["sand"]},
         {"length": 2.0, **GROUNDS["ice"]}, {"length": 4.0, **GROUNDS["k10000"]}]


def frames(gait: str, seconds: float, seed: int = 0) -> list:
    env = TerrainLabelObservation(gym.make("rhex_gym:BipedRHex-v2", track=TRACK,
                                           render_mode="rgb_array_list"))
    env.reset(seed=seed)
    out = env.render()
    action = env.unwrapped.gait_names.index(gait)
    t = 0.0
    while t < seconds:
        *_, term, trunc, info = env.step(action)
        out += env.render()
        t += info["gait"]["period"]
        if term or trunc:
            break
    env.close()
    return out


def main(argv: list[str] | None = None) -> Path:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("results/walk.gif"),
                   help="GIF to write")
    p.add_argument("--gait", default="fast", help="library gait to walk with")
    p.add_argument("--seconds", type=float, default=14.0,
                   help="simulated time to show [s]")
    a = p.parse_args(argv)
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    from PIL import Image

    images = [Image.fromarray(f).resize((480, 270), Image.LANCZOS)
              for f in frames(a.gait, a.seconds)[::2]]
    a.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = a.out.with_name(f".{a.out.name}.partial")
    images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:], duration=80,
                   loop=0, optimize=True)
    os.replace(tmp, a.out)
    print(f"{len(images)} frames ({len(images) * 0.08:.1f} s) -> {a.out}")
    return a.out


if __name__ == "__main__":
    main()
