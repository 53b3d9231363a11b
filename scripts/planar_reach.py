"""How far off the pad SoftLandingPlanar-v0's scenarios are when the burn must begin.

Flies each validation scenario with the engine off and no steering down to the study's ignition
altitude (448 m) and reports the offset the burn must remove, x + 2.6 s * vx (the burn's ~5 s,
half of it spent drifting at the arrival speed), against the stage's divert budget (the burn
removes ~15-20 m, body lift in the coast adds ~10 m: docs/physics.md). Scenarios beyond ~25-30 m
are out of reach of any policy.

    python scripts/planar_reach.py --episodes 2000
"""

from __future__ import annotations

import argparse

import numpy as np

from softland_env.batch import EnvBatch
from softland_env.harness import ScenarioSet
from softland_env.planar.family import PLANAR, PLANAR_ENV_ID

IGNITION_ALTITUDE = 448.0  # m, the study's design ignition
DRIFT_TIME = 2.6  # s


def offsets_at_ignition(scenario_set: ScenarioSet) -> np.ndarray:
    n = scenario_set.episodes
    batch = EnvBatch(n, scenario_set.params, family=PLANAR)
    batch.reset_scenarios(scenario_set.scenarios, noise_seeds=range(n))
    obs = np.zeros((n, PLANAR.n_obs), np.float32)
    rewards, term, trunc = np.zeros(n), np.zeros(n, bool), np.zeros(n, bool)
    done, offset = np.zeros(n, bool), np.zeros(n)
    coast = np.zeros((n, 3))
    h, x, vx = (PLANAR.slot(k) for k in ("altitude", "x", "lateral_speed"))
    while not done.all():
        active = ~done
        batch.step(coast, obs, rewards, term, trunc, active)
        hit = active & (batch.state[:, h] <= IGNITION_ALTITUDE)
        offset[hit] = np.abs(batch.state[hit, x] + DRIFT_TIME * batch.state[hit, vx])
        done |= hit
    return offset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=2000)
    args = parser.parse_args()
    print("| scale | sigma [m] | 99 % [m] | share > 25 m | share > 30 m |")
    print("|---|---|---|---|---|")
    for scale in (1.0, 2.0, 3.0):
        s = ScenarioSet(PLANAR_ENV_ID, args.episodes, "validation", dispersion_scale=scale)
        off = offsets_at_ignition(s)
        print(
            f"| x{scale:g} | {off.std():.1f} | {np.quantile(off, 0.99):.1f} | "
            f"{np.mean(off > 25):.3f} | {np.mean(off > 30):.3f} |"
        )


if __name__ == "__main__":
    main()
