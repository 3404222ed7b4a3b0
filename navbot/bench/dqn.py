"""NavBrain (defaults) against Stable-Baselines3 DQN (RL-Zoo hyperparameters), side by side.

Optional extra ``pip install navbot[dqn]`` (stable-baselines3 and torch; never a test
dependency). Both learners train on the same Gymnasium task and are judged by the same
greedy evaluation as ``navbot gym``: the mean return over ``--eval-episodes`` seeded
episodes every ``--eval-every`` env steps (the same episodes for both). Printed per task:
steps to first reach the env's reward threshold, the share of later evaluations still at
or above it, and process CPU seconds, with the ratio navbot / DQN. torch runs on one
thread. Hyperparameters: rl-baselines3-zoo ``hyperparams/dqn.yml`` (``ZOO`` below; the zoo's
``n_timesteps`` is the default step budget).
"""

from __future__ import annotations

import time

import numpy as np

#: rl-baselines3-zoo DQN hyperparameters (hyperparams/dqn.yml) for the tasks measured here
ZOO: dict[str, dict] = {
    "CartPole-v1": dict(
        n_timesteps=50_000, learning_rate=2.3e-3, batch_size=64, buffer_size=100_000,
        learning_starts=1000, gamma=0.99, target_update_interval=10, train_freq=256,
        gradient_steps=128, exploration_fraction=0.16, exploration_final_eps=0.04,
        net_arch=[256, 256],
    ),
    "Acrobot-v1": dict(
        n_timesteps=100_000, learning_rate=6.3e-4, batch_size=128, buffer_size=50_000,
        learning_starts=0, gamma=0.99, target_update_interval=250, train_freq=4,
        gradient_steps=-1, exploration_fraction=0.12, exploration_final_eps=0.1,
        net_arch=[256, 256],
    ),
    "MountainCar-v0": dict(
        n_timesteps=120_000, learning_rate=4e-3, batch_size=128, buffer_size=10_000,
        learning_starts=1000, gamma=0.98, target_update_interval=600, train_freq=16,
        gradient_steps=8, exploration_fraction=0.2, exploration_final_eps=0.07,
        net_arch=[256, 256],
    ),
}  # fmt: skip


def add_arguments(p) -> None:
    p.add_argument("--env", default="CartPole-v1", help=f"one of {sorted(ZOO)}")
    p.add_argument("--seeds", type=int, default=1, help="seeds per learner (0, 1, ...)")
    p.add_argument("--steps", type=int, default=0, help="env steps (0: the zoo's n_timesteps)")
    p.add_argument("--eval-every", type=int, default=2500, help="env steps between evals")
    p.add_argument("--eval-episodes", type=int, default=20, help="episodes per evaluation")
    p.add_argument("--skip-navbot", action="store_true", help="only run DQN")
    p.add_argument(
        "--skip-dqn",
        action="store_true",
        help="only run NavBrain (DQN's CPU from an earlier --out file: pair them by hand)",
    )
    p.add_argument("--out", default=None, help="write the curves and summary here (JSON)")
    p.add_argument(
        "--set",
        action="append",
        default=None,
        metavar="KEY=VALUE",
        help="NavBrain config override, as navbot gym's --set (default: none, NavBrain's "
        "defaults); add preset=planning to keep the default preset",
    )


def _first_and_share(curve: list[dict], threshold: float) -> tuple[int | None, float | None]:
    first = next((r["env_steps"] for r in curve if r["mean_return"] >= threshold), None)
    if first is None:
        return None, None
    later = [r["mean_return"] >= threshold for r in curve if r["env_steps"] >= first]
    return first, float(np.mean(later))


def train_dqn(env_id: str, steps: int, seed: int, eval_every: int, eval_episodes: int):
    """Train SB3 DQN; returns (curve rows, CPU seconds). Evaluations as in train_gym."""
    import gymnasium as gym
    import torch
    from stable_baselines3 import DQN
    from stable_baselines3.common.callbacks import BaseCallback

    from navbot.gym_brain import _seeds, evaluate_returns

    torch.set_num_threads(1)
    hp = dict(ZOO[env_id])
    hp.pop("n_timesteps")
    net_arch = hp.pop("net_arch")
    env_seed, _brain_seed, eval_seed = _seeds(seed)
    eval_envs = [gym.make(env_id) for _ in range(min(eval_episodes, 100))]
    curve: list[dict] = []
    eval_cpu = [0.0]

    def evaluate(model, t: int) -> None:
        c0 = time.process_time()

        def policy(obs):
            return model.predict(np.asarray(obs, dtype=np.float32), deterministic=True)[0]

        rets = evaluate_returns(None, policy, eval_episodes, eval_seed, envs=eval_envs)
        curve.append({"env_steps": t, "mean_return": float(np.mean(rets))})
        eval_cpu[0] += time.process_time() - c0

    class Every(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % eval_every == 0:
                evaluate(self.model, self.num_timesteps)
            return True

    cpu0 = time.process_time()
    env = gym.make(env_id)
    env.reset(seed=env_seed)
    model = DQN("MlpPolicy", env, seed=seed, policy_kwargs={"net_arch": net_arch}, **hp)
    evaluate(model, 0)
    model.learn(total_timesteps=steps, callback=Every())
    cpu = time.process_time() - cpu0 - eval_cpu[0]
    return curve, cpu


def train_navbot(env_id: str, steps: int, seed: int, eval_every: int, eval_episodes: int,
                 overrides: dict | None = None):  # fmt: skip
    """NavBrain with ``navbot gym``'s defaults (and ``overrides``, as its ``--set``);
    returns (curve rows, training CPU seconds)."""
    from navbot.commands.gym import _brain_config
    from navbot.gym_brain import train_gym

    bounds = "auto" if env_id == "CartPole-v1" else None
    c0 = time.process_time()
    run = train_gym(
        env_id, steps, seed=seed, eval_every=eval_every, eval_episodes=eval_episodes,
        config=_brain_config(env_id, dict(overrides or {})), obs_bounds=bounds,
    )  # fmt: skip
    cpu = time.process_time() - c0
    # train_gym's evaluations cost CPU too; count training only, as for DQN
    share = run.train_seconds / max(run.train_seconds + run.eval_seconds, 1e-9)
    return [{"env_steps": r["env_steps"], "mean_return": r["mean_return"]} for r in run.curve], (
        cpu * share
    )


def run(args) -> int:
    try:
        import stable_baselines3  # noqa: F401
        import torch  # noqa: F401
    except ImportError:
        print("navbot bench dqn: needs the optional extra: pip install navbot[dqn]")
        return 2
    import gymnasium as gym

    from navbot.commands.common import parse_overrides
    from navbot.io import atomic_write_json

    if args.env not in ZOO:
        raise ValueError(f"--env must be one of {sorted(ZOO)}, got {args.env!r}")
    if args.seeds < 1 or args.eval_every < 1 or args.eval_episodes < 1 or args.steps < 0:
        raise ValueError("--seeds, --eval-every, --eval-episodes must be >= 1, --steps >= 0")
    steps = args.steps or ZOO[args.env]["n_timesteps"]
    threshold = gym.spec(args.env).reward_threshold
    results: dict[str, list[dict]] = {"navbot": [], "dqn": []}
    if args.skip_navbot and args.skip_dqn:
        raise ValueError("--skip-navbot and --skip-dqn leave nothing to run")
    overrides = parse_overrides(getattr(args, "set", None))
    learners = ("dqn",) if args.skip_navbot else ("navbot",) if args.skip_dqn else ("navbot", "dqn")
    for seed in range(args.seeds):
        for name in learners:
            a = (args.env, steps, seed, args.eval_every, args.eval_episodes)
            curve, cpu = train_navbot(*a, overrides) if name == "navbot" else train_dqn(*a)
            first, share = _first_and_share(curve, threshold)
            res = {"seed": seed, "first": first, "share_after": share, "cpu": cpu, "curve": curve}
            results[name].append(res)
            print(
                f"{args.env} {name} seed {seed}: first >= {threshold} at {first} env steps, "
                f"{'-' if share is None else f'{100 * share:.0f} %'} of later evals solved, "
                f"best {max(r['mean_return'] for r in curve):.1f}, {cpu:.1f} s CPU (training)",
                flush=True,
            )
    print(f"\n{args.env}, {steps:,} env steps, {args.seeds} seed(s), threshold {threshold}")
    print(f"{'learner':<8}{'first reached (per seed)':>34}{'CPU s (median)':>16}")
    med = {}
    for name in learners:
        rs = results[name]
        med[name] = float(np.median([r["cpu"] for r in rs]))
        firsts = ", ".join("never" if r["first"] is None else f"{r['first']:,}" for r in rs)
        print(f"{name:<8}{firsts:>34}{med[name]:>16.1f}")
    if len(learners) == 2:
        print(f"CPU ratio navbot / DQN: {med['navbot'] / med['dqn']:.3f} (machine loaded: ratio)")
    if args.out:
        atomic_write_json(
            args.out,
            {
                "env_id": args.env,
                "steps": steps,
                "threshold": threshold,
                "navbot_set": overrides,
                **results,
            },  # fmt: skip
        )
        print(f"wrote {args.out}")
    return 0
