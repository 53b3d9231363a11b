"""Fit the handover gate (:mod:`agents.handover`), choose its threshold on the validation sets,
and write the hybrid's gate and cards.

    python -m agents.fit_handover [--learned ppo-jax-planar] [--decision-altitude 700]
        [--train-episodes 4000] [--epochs 100] [--output agents/hybrids/handover-planar.npz]

1. **Outcomes.** On training scenarios of their own (``--train-seed``, ``--noise-seed``: neither
   the validation nor the test sets) at x1, x2 and x3, the cascade flies every episode to the
   decision altitude; there the gate's inputs are recorded, and the flight goes on twice: the
   cascade to the ground, and the learned agent to the ground. Both outcomes are exact: what
   happens before the decision does not depend on the gate.
2. **Fit.** An MLP (tanh) on the standardised inputs with two logits learns both landings
   (binary cross-entropy), in float64 on one thread, seeded.
3. **Threshold.** The same outcomes on the validation sets (1000 per scale) give the figures of
   every threshold without flying again. The one kept lands the most at x3 among those whose
   fuel / reference at x1 is within ``--fuel-tolerance`` of the cascade's and whose success at
   x1 is not below it, and whose next lower threshold is too (a step of margin): the cascade's
   frugal burn wherever it lands.
4. **Check.** The fitted hybrid is flown on the validation sets and must give those figures
   exactly; then its card's test-set figures (1000 per scale) and the first 200 a test flies
   again.
"""

from __future__ import annotations

import dataclasses
import json
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

import agents
from agents import handover
from agents.dataclass_cli import arg, parse
from softland_env.harness import ScenarioSet
from softland_env.planar.family import PLANAR_ENV_ID

#: The dispersion scales fitted on and judged at: the leaderboard's.
SCALES = (1.0, 2.0, 3.0)
#: The thresholds tried on the validation sets (a difference of two probabilities).
THRESHOLDS = tuple(round(t, 2) for t in np.arange(-0.2, 1.0001, 0.05))


@dataclass
class FitArgs:
    learned: str = arg("ppo-jax-planar", "the shipped learned agent handed the flight")
    decision_altitude: float = arg(handover.DECISION_ALTITUDE, "where the gate decides [m]")
    train_episodes: int = arg(4000, "training scenarios per scale")
    train_seed: int = arg(424242, "seed of the training scenarios (not a harness split)")
    noise_seed: int = arg(500000, "noise seed of the training episodes (the splits use 0...)")
    hidden: int = arg(64, "width of the gate's two hidden layers")
    epochs: int = arg(100, "passes over the training outcomes")
    batch_size: int = arg(512, "minibatch of the fit")
    learning_rate: float = arg(3e-3, "Adam's step")
    weight_decay: float = arg(1e-4, "Adam's weight decay")
    seed: int = arg(0, "seed of the fit")
    fuel_tolerance: float = arg(5e-4, "fuel / reference at x1 allowed above the cascade's")
    output: Path = arg(handover.HYBRIDS_DIR / "handover-planar.npz", "the gate's file")
    test_set: bool = arg(True, "fly the test sets for the card (after the choice)")
    notes: str = arg("", "a note for the card (e.g. how this seed was picked)")

    def __post_init__(self) -> None:
        if self.train_episodes < 100:
            raise ValueError(f"train_episodes must be >= 100, got {self.train_episodes}")
        if self.epochs < 1 or self.hidden < 1 or self.batch_size < 1:
            raise ValueError("epochs, hidden and batch_size must be >= 1")
        if not self.fuel_tolerance >= 0:
            raise ValueError(f"fuel_tolerance must be >= 0, got {self.fuel_tolerance}")
        if self.learned not in agents.available():
            raise ValueError(f"learned must be a shipped agent {agents.available()}")


def outcomes(scenario_set: ScenarioSet, learned: Any, decision_altitude: float) -> dict:
    """Per scenario: the gate's inputs at the decision altitude, and the records of the cascade
    flown to the ground (``classical``) and of the agent from there (``learned``)."""
    out: dict[str, Any] = {}
    for branch, value in (("classical", False), ("learned", True)):
        policy = handover.HandoverPolicy(
            learned, handover.Always(value), scenario_set.params, decision_altitude
        )
        out[branch] = scenario_set.evaluate(policy).records
        features = np.nan_to_num(policy.features, nan=np.inf)
        if "features" in out and not np.array_equal(out["features"], features):
            raise RuntimeError("the flights before the decision differ between the branches")
        out["features"] = features
    if not np.all(np.isfinite(out["features"])):
        raise RuntimeError("some episodes ended before the decision altitude")
    return out


def fit(features: np.ndarray, landed: np.ndarray, args: FitArgs) -> handover.HandoverGate:
    """The gate's MLP fitted to ``landed`` (n, 2: the cascade, the agent), threshold 0."""
    import torch

    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    mean, std = features.mean(0), features.std(0) + 1e-9
    x = torch.tensor((features - mean) / std, dtype=torch.float64)
    y = torch.tensor(landed, dtype=torch.float64)
    k = features.shape[1]
    net = torch.nn.Sequential(
        torch.nn.Linear(k, args.hidden), torch.nn.Tanh(),
        torch.nn.Linear(args.hidden, args.hidden), torch.nn.Tanh(),
        torch.nn.Linear(args.hidden, 2),
    ).double()  # fmt: skip
    opt = torch.optim.Adam(net.parameters(), args.learning_rate, weight_decay=args.weight_decay)
    gen = torch.Generator().manual_seed(args.seed)
    for _ in range(args.epochs):
        order = torch.randperm(len(x), generator=gen)
        for i in range(0, len(x), args.batch_size):
            b = order[i : i + args.batch_size]
            loss = torch.nn.functional.binary_cross_entropy_with_logits(net(x[b]), y[b])
            opt.zero_grad()
            loss.backward()
            opt.step()
    linear = [m for m in net if isinstance(m, torch.nn.Linear)]
    layers = [(m.weight.detach().numpy().T.copy(), m.bias.detach().numpy().copy()) for m in linear]
    return handover.HandoverGate(layers, mean, std, threshold=0.0)


def figures(gate: Any, data: dict[float, dict], reference: dict) -> dict:
    """Per scale: P(success), fuel / reference and the share handed over, from the outcomes."""
    out = {}
    for scale, d in data.items():
        hand = gate.hands_over(d["features"])
        success = np.where(hand, d["learned"]["is_success"], d["classical"]["is_success"])
        success = success.astype(bool)
        fuel = np.where(hand, d["learned"]["fuel_used"], d["classical"]["fuel_used"])
        ref = reference[scale]  # the summary's ratio: over the successful reachable landings
        used = success & np.isfinite(ref) & (ref > 0)
        out[f"{scale:g}"] = {
            "p_success": float(np.mean(success)),
            "fuel_reference_ratio": float(np.mean(fuel[used] / ref[used])),
            "handed_over": float(np.mean(hand)),
        }
    return out


def choose(gate: handover.HandoverGate, data: dict, reference: dict, tolerance: float):
    """The threshold kept (module docstring, step 3) and every threshold's figures."""
    never = figures(handover.Always(False), data, reference)["1"]  # the cascade's
    curve = []
    for t in THRESHOLDS:
        gate.threshold = float(t)
        curve.append({"threshold": float(t) + 0.0, **figures(gate, data, reference)})

    def frugal(c: dict) -> bool:
        return (
            c["1"]["fuel_reference_ratio"] <= never["fuel_reference_ratio"] + tolerance
            and c["1"]["p_success"] >= never["p_success"]
        )

    # one step of margin: a threshold at the edge, where the next lower one hands the x1
    # episodes over, could tip with a refit on another machine
    allowed = [
        c for lower, c in zip(curve[:-1], curve[1:], strict=True) if frugal(c) and frugal(lower)
    ]
    best = max(allowed, key=lambda c: (c["3"]["p_success"], c["2"]["p_success"], -c["threshold"]))
    gate.threshold = best["threshold"] + 0.0  # never -0.0
    return best, curve, never


def card_markdown(card: dict[str, Any]) -> str:
    """The hybrid's human-readable card: the Hugging Face front matter, then what it is, how it
    was fitted and chosen, and its figures."""
    from agents.make_card import front_matter

    v = card["validation"]
    lines = [
        f"# {card['name']} ({card['env']}): a hybrid",
        "",
        f"{card['classical']} flies the coast. At {card['decision_altitude']:g} m (or at the "
        f"cascade's ignition, if higher) a learned gate hands the rest of the flight to the "
        f"shipped agent `{card['learned']}` where it predicts that the cascade would fail and the "
        f"agent would land (threshold {card['threshold']:g} on the difference of the two "
        "predicted chances). It is not one learned network: the cascade is a classical law, the "
        "agent was trained by RL, the gate (an MLP) was fitted to both policies' outcomes on "
        "training scenarios of their own, and the threshold was chosen on the validation sets "
        "(`agents/fit_handover.py`, docs/handover.md).",
        "",
        "    " + card["command"],
        "",
        "## Validation (1000 scenarios per scale), the thresholds tried",
        "",
        "| threshold | P(success) x1 | fuel / reference x1 | handed over x1 | P(success) x2 "
        "| P(success) x3 | handed over x3 |",
        "|---|---|---|---|---|---|---|",
    ]
    for c in v["curve"]:
        mark = " (kept)" if c["threshold"] == card["threshold"] else ""
        lines.append(
            f"| {c['threshold']:g}{mark} | {100 * c['1']['p_success']:.1f} % "
            f"| {c['1']['fuel_reference_ratio']:.4f} | {100 * c['1']['handed_over']:.1f} % "
            f"| {100 * c['2']['p_success']:.1f} % | {100 * c['3']['p_success']:.1f} % "
            f"| {100 * c['3']['handed_over']:.1f} % |"
        )
    cx = v["cascade_x1"]
    lines += [
        "",
        f"The cascade alone at x1: {100 * cx['p_success']:.1f} % on "
        f"{cx['fuel_reference_ratio']:.4f} of the reference.",
    ]
    test = card.get("test_set")
    if test:
        lines += [
            "",
            "## Test set (1000 scenarios per scale)",
            "",
            "| scale | P(success) | P(success, reachable) | fuel [kg] | fuel / reference |",
            "|---|---|---|---|---|",
        ]
        for scale, f in test["by_dispersion_scale"].items():
            lines.append(
                f"| x{scale} | {100 * f['p_success']:.1f} % "
                f"| {100 * f.get('p_success_reachable', float('nan')):.1f} % "
                f"| {f['fuel_mean']:.1f} | {f.get('fuel_reference_ratio', float('nan')):.4f} |"
            )
    if card.get("notes"):
        lines += ["", card["notes"]]
    lines += ["", f"Fitted in {card['wall_time_s']} s on {card['machine']}.", ""]
    return front_matter(card) + "\n" + "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from tqdm.auto import tqdm

    from agents.make_card import check_figures, test_figures
    from agents.policy import pretrained_file

    args = parse(FitArgs, argv, prog="python -m agents.fit_handover", description=__doc__)
    t0 = time.perf_counter()
    learned = agents.load(args.learned)
    train, valid, reference = {}, {}, {}
    bar = tqdm(total=2 * len(SCALES), desc="outcomes (train, validation)", unit="set")
    for scale in SCALES:
        ss = ScenarioSet(
            PLANAR_ENV_ID, args.train_episodes, seed=args.train_seed, dispersion_scale=scale,
            noise_seed=args.noise_seed, bounds=False,
        )  # fmt: skip
        train[scale] = outcomes(ss, learned, args.decision_altitude)
        bar.update(1)
        vs = ScenarioSet(PLANAR_ENV_ID, 1000, "validation", dispersion_scale=scale)
        valid[scale] = outcomes(vs, learned, args.decision_altitude)
        reference[scale] = vs.fuel_reference
        bar.update(1)
    bar.close()
    features = np.concatenate([train[s]["features"] for s in SCALES])
    landed = np.concatenate(
        [np.stack([train[s][b]["is_success"] for b in ("classical", "learned")], 1)
         for s in SCALES]
    ).astype(np.float64)  # fmt: skip
    print(f"fitting the gate on {len(features)} training outcomes", file=sys.stderr)
    gate = fit(features, landed, args)
    best, curve, cascade = choose(gate, valid, reference, args.fuel_tolerance)
    meta = {
        "learned": args.learned,
        "learned_sha256": handover.file_sha256(pretrained_file(args.learned)),
        "classical": "cascade-guidance",
        "decision_altitude": args.decision_altitude,
        "fit": {k: (str(v) if isinstance(v, Path) else v)
                for k, v in dataclasses.asdict(args).items()},
    }  # fmt: skip
    path = handover.save(args.output, gate, meta)
    policy = handover.load(path, learned=learned)
    for scale in SCALES:  # flown, the chosen gate gives the outcomes' figures exactly
        vs = ScenarioSet(PLANAR_ENV_ID, 1000, "validation", dispersion_scale=scale)
        s, expected = vs.evaluate(policy).summary, best[f"{scale:g}"]
        if s["p_success"] != expected["p_success"] or not np.isclose(
            s["fuel_reference_ratio"], expected["fuel_reference_ratio"], rtol=1e-12
        ):
            raise RuntimeError(f"x{scale:g}: flown {s} differs from the outcomes' {expected}")
    card: dict[str, Any] = {
        "name": "handover",
        "env": PLANAR_ENV_ID,
        "algo": "handover",
        "kind": "hybrid",
        "library": "numpy",
        "file": path.name,
        "classical": "cascade-guidance",
        "learned": args.learned,
        "decision_altitude": args.decision_altitude,
        "threshold": gate.threshold,
        "command": " ".join(["python -m agents.fit_handover", *(argv or sys.argv[1:])]),
        "training_outcomes": {
            f"{s:g}": {
                b: float(np.mean(train[s][b]["is_success"])) for b in ("classical", "learned")
            }
            for s in SCALES
        },
        "validation": {"chosen": best, "cascade_x1": cascade, "curve": curve},
        "notes": args.notes,
        "wall_time_s": None,
        "machine": f"{os.uname().machine}, {os.cpu_count()} CPU cores",
    }
    if args.test_set:
        card["test_set"] = {
            "split": "test",
            "episodes": 1000,
            "by_dispersion_scale": test_figures(policy, env_id=PLANAR_ENV_ID),
            "check": {
                "episodes": 200,
                "by_dispersion_scale": check_figures(policy, env_id=PLANAR_ENV_ID),
            },
        }
    card["wall_time_s"] = round(time.perf_counter() - t0, 1)
    path.with_suffix(".json").write_text(json.dumps(card, indent=2) + "\n")
    if args.test_set:  # the front matter's metrics are the test set's
        path.with_suffix(".md").write_text(card_markdown(card))
    print(json.dumps({"threshold": gate.threshold, "validation": best}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
