"""A probe: cascade-guidance where the divert is small, the planar ppo-jax where it is large.

    python benchmarks/probe_switch.py [--split validation] [--drifts 0 10 15 20 30 40 inf]
        [--horizon 12] [--episodes 1000] [--plot PNG]

The learned agents buy their divert with fuel at every scale, also at x1 where the lateral errors
are small; the classical laws save fuel everywhere and miss the large diverts. This probe asks
what a policy that spends fuel only where the divert needs it would score: per episode, from its
first observation alone, the predicted drift ``|x + vx * horizon|`` [m] (``horizon`` [s], about
the time to the ground) picks ``ppo-jax`` above ``drift`` and ``cascade-guidance`` below it, for
the whole episode. Both fly every cycle (each keeps its own memory, and the learned agent its
frame stack), and each row takes the one picked. Per threshold it prints the frontier's two
axes, the fuel / reference at x1 and P(success) at x3, beside P(success) at x1. It is not a
learned agent: the switch is set by hand, and the figures say where such a policy would stand
(docs/baselines.md, "A switch between the cascade and ppo-jax").
"""

from __future__ import annotations

import argparse
import math
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

import agents
from baselines.cascade import CascadeGuidancePolicy
from softland_env.harness import ScenarioSet
from softland_env.planar.family import PLANAR_ENV_ID
from softland_env.planar.observation import DRIFT_HORIZON, predicted_drift

LEARNED = "ppo-jax-planar"


class DriftSwitch:
    """``learned`` on the episodes whose first observation predicts a drift above ``drift`` [m]
    over ``horizon`` [s], ``classical`` on the others (SB3's ``predict``, batched)."""

    def __init__(self, classical, learned, drift: float, horizon: float = DRIFT_HORIZON) -> None:
        if not drift >= 0.0:
            raise ValueError(f"drift must be >= 0 m, got {drift!r}")
        if not (horizon >= 0.0 and math.isfinite(horizon)):
            raise ValueError(f"horizon must be a finite number of s >= 0, got {horizon!r}")
        self.classical, self.learned = classical, learned
        self.drift, self.horizon = float(drift), float(horizon)
        self.picks: list[bool] = []  # per episode started: whether the learned agent flies it

    def predicted_drift(self, obs: np.ndarray) -> np.ndarray:
        return predicted_drift(obs, self.horizon)

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        obs = np.asarray(obs)
        c_state, l_state, learned = state if state is not None else (None, None, None)
        start = np.ones(len(obs), bool) if episode_start is None else np.asarray(episode_start)
        pick = self.predicted_drift(obs) > self.drift
        learned = pick if learned is None else np.where(start, pick, learned)
        self.picks += [bool(b) for b in learned[start]]
        a_c, c_state = self.classical.predict(obs, state=c_state, episode_start=episode_start)
        a_l, l_state = self.learned.predict(obs, state=l_state, episode_start=episode_start)
        return np.where(learned[:, None], a_l, a_c), (c_state, l_state, learned)


class SwitchTeacher(DriftSwitch):
    """The switch as a DAgger teacher (``agents.bc.imitate(args, teacher=...)``): where a student
    flies, the cascade is told that the engine was lit, as a classical teacher is."""

    lit_memory_slot = None  # the memory is the pair's; the cascade's column is set here
    ignition_margin = None
    switch_margin = None

    def __init__(self, params, drift: float, horizon: float = DRIFT_HORIZON) -> None:
        super().__init__(CascadeGuidancePolicy(params), agents.load(LEARNED), drift, horizon)
        self.name = f"switch-{drift:g}m"

    def predict(self, obs, state=None, episode_start=None, deterministic=True):
        from agents.bc import engine_started

        if state is not None and state[0] is not None:
            c_state = np.array(state[0], copy=True)
            slot = self.classical.lit_memory_slot
            c_state[:, slot] = np.maximum(c_state[:, slot], engine_started(np.asarray(obs)))
            state = (c_state, *state[1:])
        return super().predict(obs, state, episode_start, deterministic)


def distil(drift: float, seed: int, output_dir: str, eval_episodes: int) -> None:
    """DAgger of the switch into SB3's PPO network with ppo-jax's 4 stacked observations (the
    settings of the 0.8.5 distillation probe), then the student on the validation sets."""
    from agents.bc import ImitateArgs, imitate
    from softland_env import env_params

    args = ImitateArgs(
        algo="ppo", env=PLANAR_ENV_ID, config="agents/hyperparams/ppo-distill.yml",
        action_transform="lit_throttle", fit_space="raw", episodes=300, dagger_rounds=5,
        epochs=6, dispersion_scale=3.0, eval_episodes=200, seed=seed, output_dir=output_dir,
    )  # fmt: skip
    best = imitate(args, teacher=SwitchTeacher(env_params(PLANAR_ENV_ID), drift))
    student = agents.load(str(best))
    for scale in (1.0, 3.0):
        ss = ScenarioSet(PLANAR_ENV_ID, 1000, "validation", dispersion_scale=scale)
        s = ss.evaluate(student, first=eval_episodes).summary
        print(
            f"student of the {drift:g} m switch, x{scale:g}, {eval_episodes} validation "
            f"scenarios: P(success) {100 * s['p_success']:.1f} %, fuel {s['fuel_mean']:.1f} kg, "
            f"fuel / reference {s.get('fuel_reference_ratio', math.nan):.4f}"
        )


def plot(points: list[tuple[float, float, float]], path: str, split: str) -> None:
    """The switch's sweep (threshold, fuel / reference x1, P(success) x3) on the planar
    frontier's axes, beside the classical curves and the agents of results/frontier.json (the
    leaderboard's, on the validation set)."""
    import json
    from pathlib import Path

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frontier = json.loads(Path("results/frontier.json").read_text())[PLANAR_ENV_ID]
    fig, ax = plt.subplots(figsize=(7.5, 5))
    curves = {**frontier["curves"], **frontier["stored_curves"]}
    for i, (name, curve) in enumerate(curves.items()):
        pts = sorted((p["fuel"], p["p_success_x3"]) for p in curve["points"])
        ax.plot([f for f, _ in pts], [p for _, p in pts], ("o-", "s--", "v:")[i % 3],
                color="black", ms=4, label=f"{name}, ignition margin swept")  # fmt: skip
    for name, point in frontier["policies"].items():
        ax.plot(point["fuel"], point["p_success_x3"], "D", ms=8, label=name)
    pts = [(f, p, d) for d, f, p in points if math.isfinite(f)]
    ax.plot([f for f, _, _ in pts], [p for _, p, _ in pts], "^-", color="tab:red", ms=6,
            label=f"switch: ppo-jax above the predicted drift ({split})")  # fmt: skip
    for f, p, d in pts:
        ax.annotate(f"{d:g} m", (f, p), textcoords="offset points", xytext=(5, -10), fontsize=7)
    ax.set_xlabel(frontier["fuel"]["label"])
    ax.set_ylabel(frontier["success"]["label"])
    ax.set_title("SoftLandingPlanar-v0: a drift switch between cascade-guidance and ppo-jax")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--split", default="validation", choices=["test", "validation"])
    parser.add_argument(
        "--drifts", type=float, nargs="+", default=[0, 10, 15, 20, 30, 40, math.inf]
    )
    parser.add_argument("--horizon", type=float, default=DRIFT_HORIZON, help="s (default 12)")
    parser.add_argument("--episodes", type=int, default=1000)
    parser.add_argument(
        "--distil",
        type=float,
        metavar="DRIFT",
        help="instead: distil the switch at this threshold into SB3's PPO (DAgger) and score it",
    )
    parser.add_argument("--plot", metavar="PNG", help="also draw the sweep on the frontier's axes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--output-dir", default="runs/switch_distil")
    args = parser.parse_args(argv)
    if args.distil is not None:
        distil(args.distil, args.seed, args.output_dir, args.episodes)
        return
    sets = {
        s: ScenarioSet(PLANAR_ENV_ID, args.episodes, args.split, dispersion_scale=s)
        for s in (1.0, 3.0)
    }
    print(f"{args.split}, {args.episodes} scenarios per scale, horizon {args.horizon:g} s")
    print("| drift [m] | learned share x1 / x3 | P(success) x1 | fuel / reference x1 | "
          "fuel x1 [kg] | P(success) x3 |")  # fmt: skip
    print("|---|---|---|---|---|---|")
    points = []
    for drift in args.drifts:
        row = {}
        for scale, ss in sets.items():
            policy = DriftSwitch(
                CascadeGuidancePolicy(ss.params), agents.load(LEARNED), drift, args.horizon
            )
            summary = ss.evaluate(policy).summary
            row[scale] = {**summary, "learned_share": float(np.mean(policy.picks))}
        x1, x3 = row[1.0], row[3.0]
        ratio = x1.get("fuel_reference_ratio", math.nan)
        print(
            f"| {drift:g} | {x1['learned_share']:.3f} / {x3['learned_share']:.3f} | "
            f"{100 * x1['p_success']:.1f} % | {ratio:.4f} | {x1['fuel_mean']:.1f} | "
            f"{100 * x3['p_success']:.1f} % |"
        )
        points.append((drift, ratio, x3["p_success"]))
    if args.plot:
        plot(points, args.plot, args.split)


if __name__ == "__main__":
    main()
