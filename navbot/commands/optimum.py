"""``navbot optimum WORLD``: the minimum-time limit by value iteration, cached."""

from __future__ import annotations

import sys

import numpy as np

from navbot.commands.common import positive_int

WORLD_CHOICES = ["mountain-car", "hill"]
#: grid nodes per dimension by default: the hill samples pymunk for every node and action
DEFAULT_GRID = {"mountain-car": 1201, "hill": 301}


def register(sub) -> None:
    p = sub.add_parser("optimum", help="compute a world's optimum (minimum-time policy)")
    p.add_argument("world", choices=WORLD_CHOICES)
    p.add_argument(
        "--grid",
        type=positive_int,
        default=None,
        help="value-iteration nodes per state dimension (default: mountain-car 1201, hill 301)",
    )
    p.add_argument("--amplitude", type=float, default=1.0, help="engine amplitude A")
    p.add_argument("--no-cache", action="store_true", help="recompute even if cached")
    p.set_defaults(func=run)


def optimum_summary(
    world_name: str,
    grid: int | None = None,
    amplitude: float = 1.0,
    use_cache: bool = True,
    verbose: bool = True,
) -> dict:
    from navbot.optimum import optimum_for
    from navbot.worlds import make_world

    world = make_world(world_name, amplitude=amplitude)
    if grid is None:
        grid = DEFAULT_GRID.get(world_name, 1201)

    def progress(it, change):
        if verbose:
            print(f"  value iteration {it}: max change {change:.2e}", file=sys.stderr)

    summary, _ = optimum_for(
        world,
        np.arange(3),
        shape=(grid, grid),
        use_cache=use_cache,
        progress=progress,
        # worlds with tunable physics put their constants in the cache key
        key_extra=world.optimum_key() if hasattr(world, "optimum_key") else None,
    )
    return summary


def run(args) -> int:
    s = optimum_summary(args.world, args.grid, args.amplitude, not args.no_cache)
    grid = s["shape"][0]
    print(
        f"optimum of {args.world} (A={s['amplitude']}, grid {grid}x{grid}, "
        f"{s['n_starts']} starts, cap {s['cap']}):"
    )
    print(
        f"  mean {s['mean']:.2f} steps, median {s['median']:.0f}, max {s['max']}, "
        f"success {100 * s['success']:.1f}%"
    )
    print(f"  cached in {s['cache_file']}")
    return 0
