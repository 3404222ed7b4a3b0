"""Screenshots of every demo, headless: the images at the top of the README.

    python demos/screenshots.py                 # writes runs/screenshots/*.png
    python demos/screenshots.py --out DIR

Runs each demo for a short simulated time (the hill car 50 simulated minutes, the arena
60 s, the chase 120 s), with seed 0, and keeps its last frame. The README's images in
docs/img/demo-*.png are copies of this script's output.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def shots(out: Path) -> list[tuple[str, list[str], Path]]:
    """(name, demo command line, the PNG it leaves) for every demo."""
    tmp = Path(tempfile.mkdtemp(prefix="navbot-shots-"))
    return [
        (
            "hill",
            ["hill_car.py", "--headless", "--seconds", "3000", "--frames", "0", "--out", str(tmp)],
            tmp / "final.png",
        ),
        ("arena", ["arena.py", "--headless", "--seconds", "60", "--png", str(out / "arena.png")],
         out / "arena.png"),
        ("chase", ["chase.py", "--headless", "--seconds", "120", "--png", str(out / "chase.png")],
         out / "chase.png"),
    ]  # fmt: skip


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="runs/screenshots", help="folder for the PNGs")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    env = {**os.environ, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    root = str(HERE.parent)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    for name, cmd, png in shots(out):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, str(HERE / cmd[0]), *cmd[1:]], env=env, check=True)
        target = out / f"{name}.png"
        if png != target:
            shutil.copyfile(png, target)
        print(f"wrote {target} ({time.perf_counter() - t0:.0f} s)", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
