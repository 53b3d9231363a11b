"""A probe of the handover (agents.handover): where the learned agent can take over from the
cascade, what a perfect gate would score, and what a hand-set rule scores beside the learned gate.

    python benchmarks/probe_handover.py [--split validation] [--altitudes 2500 1500 1200 900 700]
        [--decision-altitude 700] [--plot docs/figures/handover_decisions.png]

1. **Where the agent can take over.** The cascade flies every episode down to an altitude, the
   planar ``ppo-jax`` from there (every episode handed over; 2500 m is above the start: the
   agent alone). P(success) and fuel / reference at x1 and x3 per altitude.
2. **At the decision altitude**, per scenario, both branches (the cascade to the ground; the agent
   from there): the perfect gate (hand over exactly where the cascade fails and the agent lands),
   and the hand-set rule ``|x + vx T| > d`` over a grid of T [s] and d [m], against the shipped
   learned gate on the same outcomes.

Every figure is on the first 1000 scenarios of ``--split`` per scale (the validation sets by
default: the gate's threshold was chosen there, so its figures here are not unbiased; the test
sets are the leaderboard's). Findings: docs/baselines.md, "The handover".
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

import agents
from agents import handover
from agents.fit_handover import outcomes
from softland_env.harness import ScenarioSet
from softland_env.planar.family import PLANAR_ENV_ID

LEARNED = "ppo-jax-planar"


def ratio(fuel: np.ndarray, success: np.ndarray, reference: np.ndarray) -> float:
    """The summary's fuel / reference: over the successful landings of reachable scenarios."""
    used = success & np.isfinite(reference) & (reference > 0)
    return float(np.mean(fuel[used] / reference[used]))


def plot(data: dict, hand: dict, x: dict, vx: dict, path: str, split: str) -> None:
    """Where the gate hands over at x3: the drift x + 8 vx and the cascade's wind estimate at
    the decision, coloured by the branch flown, open where that branch fails."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = data[3.0]
    wind = d["features"][:, handover.GATE_FEATURES.index("wind_estimate")]
    drift = x[3.0] + 8.0 * vx[3.0]
    fig, ax = plt.subplots(figsize=(7.5, 5))
    for handed, colour, label in (
        (False, "tab:blue", "cascade kept"),
        (True, "tab:orange", "handed to ppo-jax"),
    ):
        rows = hand[3.0] == handed
        branch = d["learned" if handed else "classical"]["is_success"].astype(bool)
        ok, bad = rows & branch, rows & ~branch
        ax.scatter(drift[ok], wind[ok], s=9, c=colour, label=f"{label}, lands")
        ax.scatter(drift[bad], wind[bad], s=16, facecolors="none", edgecolors=colour,
                   label=f"{label}, fails")  # fmt: skip
    ax.set_xlabel("x + 8 s * vx at the decision [m]")
    ax.set_ylabel("the cascade's wind estimate at the decision [m/s]")
    ax.set_title(f"handover at 700 m: the gate's choice, x3, {split} set")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--split", default="validation", choices=["validation", "test"])
    parser.add_argument(
        "--altitudes", type=float, nargs="+", default=[2500, 1500, 1200, 900, 700, 550]
    )
    parser.add_argument("--decision-altitude", type=float, default=handover.DECISION_ALTITUDE)
    parser.add_argument("--plot", metavar="PNG", help="draw the gate's choices at x3")
    args = parser.parse_args(argv)
    learned = agents.load(LEARNED)
    sets = {s: ScenarioSet(PLANAR_ENV_ID, 1000, args.split, dispersion_scale=s) for s in (1.0, 3.0)}
    print(f"1. the cascade down to an altitude, {LEARNED} from there ({args.split}, 1000 a scale)")
    for altitude in args.altitudes:
        row = []
        for scale, ss in sets.items():
            policy = handover.HandoverPolicy(learned, handover.Always(True), ss.params, altitude)
            s = ss.evaluate(policy).summary
            p, r = s["p_success"], s["fuel_reference_ratio"]
            row.append(f"x{scale:g} {100 * p:.1f} % on {r:.4f}")
        print(f"   {altitude:6.0f} m: " + " | ".join(row))
    gate = handover.load("handover-planar", learned=learned).gate
    data = {s: outcomes(ss, learned, args.decision_altitude) for s, ss in sets.items()}
    ref = {s: ss.fuel_reference for s, ss in sets.items()}
    x, vx = {}, {}
    for s, d in data.items():
        m = handover.HandoverPolicy(learned, gate).classical.measurements(
            d["features"][:, :13].astype(np.float32)
        )
        x[s], vx[s] = m.x, m.lateral_speed

    def score(hand: dict[float, np.ndarray]) -> str:
        out = []
        for s, d in data.items():
            won = np.where(hand[s], d["learned"]["is_success"], d["classical"]["is_success"])
            won = won.astype(bool)
            fuel = np.where(hand[s], d["learned"]["fuel_used"], d["classical"]["fuel_used"])
            out.append(
                f"x{s:g} {100 * won.mean():.1f} % on {ratio(fuel, won, ref[s]):.4f} "
                f"(handed over {100 * hand[s].mean():.1f} %)"
            )
        return " | ".join(out)

    print(f"2. at {args.decision_altitude:g} m, both branches per scenario")
    never = {s: np.zeros(len(d["features"]), bool) for s, d in data.items()}
    print(f"   the cascade throughout: {score(never)}")
    perfect = {
        s: ~d["classical"]["is_success"].astype(bool) & d["learned"]["is_success"].astype(bool)
        for s, d in data.items()
    }
    print(f"   the perfect gate: {score(perfect)}")
    learned_gate = {s: gate.hands_over(d["features"]) for s, d in data.items()}
    print(f"   the shipped learned gate: {score(learned_gate)}")
    if args.plot:
        plot(data, learned_gate, x, vx, args.plot, args.split)
    print("   the rule |x + vx T| > d:")
    for horizon in (0.0, 4.0, 8.0, 12.0):
        for drift in (10.0, 15.0, 20.0, 25.0, 30.0):
            hand = {s: np.abs(x[s] + vx[s] * horizon) > drift for s in data}
            print(f"     T {horizon:4.1f} s, d {drift:4.1f} m: {score(hand)}")


if __name__ == "__main__":
    main()
