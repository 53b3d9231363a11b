"""A probe: where cascade-guidance fails on the planar landing, and what a learned agent flies.

    python benchmarks/probe_cascade_failures.py [--episodes 200] [--scale 3] [--no-ignition]
        [--mpc]

Flies cascade-guidance and the planar ``ppo-jax`` on the first ``--episodes`` validation
scenarios of the 1000-scenario set at ``--scale`` and prints, for the scenarios the cascade fails
and the agent lands (and over all), each law's ignition altitude, burn time, peak tilt and peak
pitch rate in the burn, lateral speed and miss at touchdown. Then (unless ``--no-ignition``) two
ignition probes of the laws that share the cascade's loops:

- ``reference ignition``: the engine lit at the stored convex reference's ignition altitude of
  each scenario (perfect knowledge: what the minimum-fuel one-burn landing does);
- ``earlier on failures``: the cascade's ignition margin lowered to 0.8 and 0.7 on the scenarios
  the cascade fails (chosen by their outcome: an oracle), 0.93 elsewhere;

and (always) a sweep of the attitude loop's rate bound (``max_turn_rate``); with ``--mpc`` the
two ignition probes also fly the lateral MPC of ``benchmarks/probe_lateral_mpc.py``. Each prints
P(success), the success on the cascade's failures and the criteria missed. Validation only.
Measured figures: docs/baselines.md, "convex-guidance", Choices.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from baselines.cascade import CascadeGuidancePolicy, decode_planar
from baselines.convex import ConvexGuidancePolicy
from softland_env.harness import ScenarioSet
from softland_env.planar.family import PLANAR_ENV_ID
from softland_env.planar.records import CRITERIA

#: What a law flies, per episode, from its observations: peak tilt and pitch rate in the burn.
PEAKS = ("peak_tilt", "peak_pitch_rate")
#: The per-episode records compared.
RECORDS = ("ignition_altitude", "burn_time", "lateral_speed", "miss_distance", "landing_speed")


class ObservationLog:
    """A policy that flies ``policy`` and keeps every observation batch it was given."""

    def __init__(self, policy) -> None:
        self.policy = policy
        self.observations: list[np.ndarray] = []

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        self.observations.append(np.array(observation, dtype=np.float64))
        return self.policy.predict(observation, state, episode_start, deterministic)

    def peaks(self, stage) -> dict[str, np.ndarray]:
        """Each episode's largest |tilt| [deg] and |pitch rate| [deg/s] while the engine burns
        above the ground (0 where it never burned)."""
        out = {k: np.zeros(self.observations[0].shape[0]) for k in PEAKS}
        for obs in self.observations:
            m = decode_planar(obs, stage)
            burning = (m.flow > 0) & (m.altitude > 0)
            for key, value in (("peak_tilt", m.tilt), ("peak_pitch_rate", m.pitch_rate)):
                peak = np.where(burning, np.degrees(np.abs(value)), 0.0)
                out[key] = np.maximum(out[key], peak)
        return out


def fly(policy, ss: ScenarioSet, first: int, log: bool = False) -> dict[str, np.ndarray]:
    """The records of ``policy`` on the set's first ``first`` scenarios (and its peaks)."""
    flown = ObservationLog(policy) if log else policy
    records = dict(ss.evaluate(flown, first=first).records)
    if log:
        records.update(flown.peaks(ss.params))
    return records


def ignition_at(cls, altitude: np.ndarray):
    """``cls`` (a cascade-guidance law) with the engine lit where the altitude first falls to
    ``altitude`` [m] (one per row): before, the rule's margin is raised to 0.999, so that the
    rule itself does not light it first; at the altitude, lowered to nothing."""

    class Lit(cls):
        def act(self, m, memory):
            self.ignition_margin = np.where(m.altitude <= altitude, 1e-6, 0.999)
            return super().act(m, memory)

    Lit.__name__ = f"{cls.__name__}AtAltitude"
    return Lit


def line(name: str, rec: dict[str, np.ndarray], failures: np.ndarray) -> str:
    success = rec["is_success"].astype(bool)
    missed = {c: int((~rec[c].astype(bool)).sum()) for c in CRITERIA}
    return json.dumps(
        {
            "law": name,
            "p_success": round(float(success.mean()), 3),
            "on_cascade_failures": (
                round(float(success[failures].mean()), 3) if failures.any() else None
            ),
            "fuel_mean": round(float(rec["fuel_used"].mean()), 1),
            "missed": missed,
        }
    )


def main(argv: list[str] | None = None) -> None:
    import agents

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=200)
    parser.add_argument("--scale", type=float, default=3.0)
    parser.add_argument("--no-ignition", action="store_true", help="skip the ignition probes")
    parser.add_argument("--mpc", action="store_true", help="the ignition probes fly the MPC too")
    args = parser.parse_args(argv)
    if not 0 < args.episodes <= 1000:
        parser.error("--episodes must be in 1..1000")
    ss = ScenarioSet(PLANAR_ENV_ID, 1000, "validation", dispersion_scale=args.scale)
    n = args.episodes
    cascade = fly(CascadeGuidancePolicy(ss.params), ss, n, log=True)
    agent = fly(agents.load("ppo-jax-planar"), ss, n, log=True)
    failures = ~cascade["is_success"].astype(bool)
    picked = failures & agent["is_success"].astype(bool)
    print(
        f"x{args.scale:g}, {n} validation scenarios: the cascade fails {int(failures.sum())}, "
        f"ppo-jax lands {int(picked.sum())} of them; ppo-jax fails "
        f"{int((~agent['is_success'].astype(bool)).sum())}"
    )
    for key in RECORDS + PEAKS if picked.any() else ():
        c, a = cascade[key], agent[key]
        print(
            f"  {key:18s} mean on those {int(picked.sum())}: cascade {np.nanmean(c[picked]):8.2f}"
            f"  ppo-jax {np.nanmean(a[picked]):8.2f}   | all: cascade {np.nanmean(c):8.2f}"
            f"  ppo-jax {np.nanmean(a):8.2f}"
        )
    for rate in (8.8, 12.0, 16.0):
        rec = fly(CascadeGuidancePolicy(ss.params, max_turn_rate=rate), ss, n)
        print(line(f"cascade-guidance, max_turn_rate {rate:g} deg/s", rec, failures))
    if args.no_ignition:
        return
    mpc = []
    if args.mpc:
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from probe_lateral_mpc import LateralMPCGuidance

        mpc = [LateralMPCGuidance]
    reference = ss.reference
    if reference is None:
        print("no stored convex reference for this set: the reference-ignition probe is skipped")
    else:
        h_ref = np.asarray(reference["ignition_altitude"][:n])
        for cls in (CascadeGuidancePolicy, ConvexGuidancePolicy, *mpc):
            rec = fly(ignition_at(cls, h_ref)(ss.params), ss, n)
            print(line(f"{cls.name}, reference ignition", rec, failures))
    for cls in (CascadeGuidancePolicy, *mpc):
        for margin in (0.8, 0.7):
            policy = cls(ss.params)
            policy.ignition_margin = np.where(failures, margin, policy.ignition_margin)
            rec = fly(policy, ss, n)
            print(line(f"{cls.name}, margin {margin} on the cascade's failures", rec, failures))


if __name__ == "__main__":
    main()
