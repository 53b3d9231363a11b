"""``softland train --backend jax``: PPO on the JAX twin, every seed in one program
(:mod:`agents.jax_ppo`), then the report over seeds that ``softland train --seeds`` writes.

::

    softland train --backend jax --algo ppo --seeds 0-15 [--env SoftLanding-v0] [--total-steps N]
        [--output-dir runs/ppo-jax] [--ship-as ppo-jax] [any option of agents.jax_ppo.JaxPPOArgs]

Writes ``OUTPUT_DIR/seed_<s>/policy.npz`` (the seed's best policy of the program's own
validation, a numpy policy the harness flies without JAX) and ``OUTPUT_DIR/seeds_report.{json,md}``:
each seed's policy scored by the numba harness on the VALIDATION set at x1, x2, x3
(:func:`softland.sweeps.score_model`), the IQM and bootstrap interval over seeds
(:func:`softland.sweeps.seeds_report`), and the time to solve.

**Time to solve** (the issue's definition): the env steps until a seed's first in-program
validation with P(Vk <= 2) >= 99 % at x1 (200 VALIDATION scenarios, every ``--eval-every``
updates), divided by the single-seed throughput of the same program, updates and validations
included (measured first, on a short one-seed run of the same settings). The over-seeds run's
own wall time is reported beside it.

``--ship-as NAME`` copies the median seed (the seeds sorted by the project's rank of their
validation scores, :func:`agents.make_card.median_seed`) to ``agents/pretrained/<stem>.npz``
with its cards (``.json``, and ``.md`` with the Hugging Face front matter of
:mod:`agents.make_card`), scored on the TEST set.
"""

from __future__ import annotations

import dataclasses
import json
import math
import platform
import shlex
import shutil
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from softland_env.io import strict_json, write_json, write_text


def requested(argv: Sequence[str]) -> bool:
    """Whether a ``softland train`` command line asks for ``--backend jax``."""
    argv = list(argv)
    for i, a in enumerate(argv):
        if a == "--backend" and i + 1 < len(argv) and argv[i + 1] == "jax":
            return True
        if a == "--backend=jax":
            return True
    return False


def _parser():
    import argparse

    p = argparse.ArgumentParser(
        prog="softland train --backend jax", add_help=False, allow_abbrev=False
    )
    p.add_argument("--backend", choices=("jax",), required=True)
    p.add_argument("--algo", choices=("ppo",), default="ppo")
    p.add_argument("--seeds", default="0", help="seeds trained in one program (0-15, 0,2,7)")
    p.add_argument(
        "--report-episodes",
        type=int,
        default=1000,
        help="validation scenarios per scale of the report",
    )
    p.add_argument("--ship-as", default=None, help="ship the median seed under this name")
    p.add_argument(
        "--no-throughput", action="store_true", help="skip the single-seed throughput run"
    )
    p.add_argument(
        "--report-only",
        action="store_true",
        help="train nothing: score the seeds saved under OUTPUT_DIR/seed_<s> and write the report",
    )
    p.add_argument(
        "--merge",
        nargs="+",
        default=None,
        metavar="RUN_DIR",
        help="train nothing: pool the seeds of these runs' reports into OUTPUT_DIR/seeds_report",
    )
    p.add_argument(
        "--single-seed-throughput",
        default=None,
        metavar="JSON",
        help="with --merge: the single-seed throughput measured apart (agents.jax_ppo.throughput's "
        "record as a JSON file), where no part measured one",
    )
    p.add_argument(
        "--ship-only",
        action="store_true",
        help="train nothing: ship the median seed of OUTPUT_DIR/seeds_report.json (--ship-as)",
    )
    p.add_argument(
        "--ablate",
        action="store_true",
        help="instead: the recipe with each of its parts taken out (agents.jax_ppo.ABLATIONS), "
        "every variant on every seed in one program; writes OUTPUT_DIR/ablation.{json,md}",
    )
    return p


def main(argv: Sequence[str]) -> int:
    from agents.dataclass_cli import build_parser
    from agents.jax_ppo import JaxPPOArgs

    argv = list(argv)
    ours = _parser()
    if "-h" in argv or "--help" in argv:
        ours.print_help()
        build_parser(JaxPPOArgs, prog="softland train --backend jax").print_help()
        return 0
    ns, rest = ours.parse_known_args(argv)
    inner = build_parser(JaxPPOArgs, prog="softland train --backend jax")
    fields = vars(inner.parse_args(rest))
    try:
        cfg = JaxPPOArgs(**fields)
        from agents.jax_ppo import use_cpu_devices

        use_cpu_devices(cfg.cpu_devices)  # before anything imports JAX
        from softland.sweeps import parse_seeds

        seeds = parse_seeds(ns.seeds)
        command = shlex.join(["softland", "train", *argv])
        if ns.merge or ns.ship_only:
            path = Path(cfg.output_dir) / "seeds_report.json"
            report = (
                merge_reports(ns.merge, cfg.output_dir, command, ns.single_seed_throughput)
                if ns.merge
                else json.loads(path.read_text())
            )
            if ns.ship_as:
                card = ship(report, ns.ship_as)
                print(f"shipped seed {card['seed']} as agents/pretrained/{card['file']}")
            print(format_report(report))
            return 0
        if ns.ablate:
            text = ablation_report(cfg, seeds, shlex.join(["softland", "train", *argv]))
            print(text)
            return 0
        report = train_and_report(
            cfg,
            seeds,
            episodes=ns.report_episodes,
            command=shlex.join(["softland", "train", *argv]),
            measure_throughput=not ns.no_throughput,
            report_only=ns.report_only,
        )
        if ns.ship_as:
            card = ship(report, ns.ship_as)
            print(f"shipped seed {card['seed']} as agents/pretrained/{card['file']}")
    except (ValueError, ImportError) as exc:
        print(f"softland train: error: {exc}", file=sys.stderr)
        return 2
    print(format_report(report))
    print(f"wrote {report['run_dir']}/seeds_report.json and seeds_report.md")
    return 0


def _num(x: Any) -> float:
    """A figure of a report read back from JSON (NaN was written as null)."""
    return math.nan if x is None else float(x)


def _log(text: str) -> None:
    print(text, flush=True)


def _load() -> str:
    try:
        with open("/proc/loadavg") as f:
            return " ".join(f.read().split()[:3])
    except OSError:
        return "n/a"


def train_and_report(
    cfg: Any,
    seeds: Sequence[int],
    episodes: int = 1000,
    command: str | None = None,
    measure_throughput: bool = True,
    chunk: int = 2,
    report_only: bool = False,
) -> dict[str, Any]:
    """Train ``seeds`` in one program, score them with the harness, write the report.
    ``chunk``: evaluation periods per call of the compiled program (progress between calls)."""
    from agents import jax_ppo
    from softland.sweeps import SCALES, score_model, seeds_report

    run_dir = Path(cfg.output_dir).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    load_before = _load()
    if report_only:  # the seeds' saved policies and curves (e.g. a run ended early)
        trained = _from_disk(seeds, run_dir)
    else:
        trained = jax_ppo.train_seeds(cfg, seeds, run_dir, chunk=chunk, log=_log)
    load_after = _load()
    wall = time.perf_counter() - t0
    single = None
    if measure_throughput:  # after the run: its policies are saved first
        single = {"load_before": _load()}
        single.update(jax_ppo.throughput(cfg, 1))
        single["load_after"] = _load()
    rate = single["steps_per_s"] if single else None
    results = []
    t1 = time.perf_counter()
    for rec in trained["records"]:
        steps = rec["steps_to_solve"]
        solved = None
        if steps is not None:
            solved = {
                "wall_s": steps / rate if rate else math.nan,
                "timesteps": steps,
                "phase": "rl",
            }
        results.append(
            {
                "seed": rec["seed"],
                "model": rec["model"],
                "timesteps": rec["timesteps"],
                "selected_at_steps": rec["selected_at_steps"],
                "train_wall_s": trained["run_s"] / len(seeds),
                "time_to_solve": solved,
                "scores": score_model(rec["model"], SCALES, episodes, cfg.env_settings(), cfg.env),
                "in_program_validation": _curve_summary(rec["curve"], trained["scales"]),
            }
        )
    report = seeds_report(results, SCALES, episodes)
    solved_steps = [r["time_to_solve"]["timesteps"] for r in results if r["time_to_solve"]]
    times = [r["time_to_solve"]["wall_s"] if r["time_to_solve"] else math.inf for r in results]
    report.update(
        {
            "algo": "ppo (JAX, agents.jax_ppo)",
            "backend": "jax",
            "env": cfg.env,
            "workers": None,
            "wall_time_s": wall,
            "score_wall_s": time.perf_counter() - t1,
            "compile_s": trained["compile_s"],
            "run_s": trained["run_s"],
            "load_average": {"before": load_before, "after": load_after},
            "command": command,
            "train_args": dataclasses.asdict(cfg),
            "run_dir": str(run_dir),
            "single_seed_throughput": single,
            "all_seeds_steps_per_s": sum(r["timesteps"] for r in results) / trained["run_s"],
            "solved": {
                "seeds": [r["seed"] for r in results if r["time_to_solve"]],
                "failed": [r["seed"] for r in results if not r["time_to_solve"]],
                "median_time_to_solve_s": float(np.median(times)),
                "median_steps_to_solve": float(np.median(solved_steps)) if solved_steps else None,
            },
            "machine": _machine(),
        }
    )
    report["evaluation"]["model"] = (
        "each seed's best policy of the program's own validation (200 VALIDATION scenarios at x1 "
        "and x3 every eval_every updates), saved as seed_<s>/policy.npz and flown by the harness"
    )
    write_json(run_dir / "seeds_report.json", strict_json(report), indent=2)
    write_text(run_dir / "seeds_report.md", format_report(report))
    return report


#: Training arguments that may differ between the parts of one merged report.
MERGE_FREE_ARGS = ("output_dir", "cpu_devices", "snapshots")  # none changes a policy


def check_same_settings(parts: Sequence[str | Path], reports: Sequence[Mapping[str, Any]]) -> None:
    """Raise ``ValueError`` where the parts' training arguments differ (beyond
    :data:`MERGE_FREE_ARGS`): pooled seeds must come from one recipe. An argument a part's
    report lacks (a run older than the argument) counts as its default."""
    from agents.jax_ppo import JaxPPOArgs

    defaults = {f.name: f.default for f in dataclasses.fields(JaxPPOArgs)}
    first = {**defaults, **reports[0]["train_args"]}
    for part, rep in zip(parts[1:], reports[1:], strict=True):
        other = {**defaults, **rep["train_args"]}
        diff = sorted(
            k
            for k in set(first) | set(other)
            if k not in MERGE_FREE_ARGS and first.get(k) != other.get(k)
        )
        if diff:
            shown = ", ".join(f"{k}: {first.get(k)!r} vs {other.get(k)!r}" for k in diff)
            raise ValueError(
                f"--merge: {parts[0]} and {part} were trained with different settings ({shown})"
            )


def merge_reports(
    parts: Sequence[str | Path],
    out_dir: str | Path,
    command: str,
    throughput_file: str | Path | None = None,
) -> dict:
    """One report over the seeds of several runs (each ``<part>/seeds_report.json``, same
    settings; e.g. the seeds split over several processes): the per-seed entries pooled and the
    statistics over seeds taken again; the time to solve at the single-seed throughput of the
    part that measured it (every seed's steps to solve divided by that one rate)."""
    from softland.sweeps import seeds_report

    reports = [json.loads((Path(p) / "seeds_report.json").read_text()) for p in parts]
    check_same_settings(parts, reports)
    rates = [r["single_seed_throughput"] for r in reports if r.get("single_seed_throughput")]
    if throughput_file is not None:
        rates.insert(0, json.loads(Path(throughput_file).read_text()))
    rate = rates[0]["steps_per_s"] if rates else None
    results = []
    for rep in reports:
        for r in rep["per_seed"]:
            r = dict(r)
            if r.get("time_to_solve"):
                r["time_to_solve"] = {
                    **r["time_to_solve"],
                    "wall_s": r["time_to_solve"]["timesteps"] / rate if rate else math.nan,
                }
            results.append(r)
    results.sort(key=lambda r: r["seed"])
    first = reports[0]
    ev = first["evaluation"]
    report = seeds_report(results, ev["scales"], ev["episodes_per_scale"])
    report["evaluation"]["model"] = first["evaluation"]["model"]
    solved_steps = [r["time_to_solve"]["timesteps"] for r in results if r["time_to_solve"]]
    times = [r["time_to_solve"]["wall_s"] if r["time_to_solve"] else math.inf for r in results]
    report.update(
        {
            **{k: first[k] for k in ("algo", "backend", "env", "workers", "train_args", "machine")},
            "parts": [str(p) for p in parts],
            "part_commands": [r["command"] for r in reports],
            "command": command,
            "wall_time_s": max(_num(r["wall_time_s"]) for r in reports),
            "compile_s": max(_num(r["compile_s"]) for r in reports),
            "run_s": max(_num(r["run_s"]) for r in reports),
            "load_average": {
                "before": ", ".join(r["load_average"]["before"] for r in reports),
                "after": ", ".join(r["load_average"]["after"] for r in reports),
            },
            "single_seed_throughput": rates[0] if rates else None,
            "all_seeds_steps_per_s": sum(_num(r["all_seeds_steps_per_s"]) for r in reports),
            "solved": {
                "seeds": [r["seed"] for r in results if r["time_to_solve"]],
                "failed": [r["seed"] for r in results if not r["time_to_solve"]],
                "median_time_to_solve_s": float(np.median(times)),
                "median_steps_to_solve": float(np.median(solved_steps)) if solved_steps else None,
            },
            "run_dir": str(Path(out_dir).resolve()),
        }
    )
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "seeds_report.json", strict_json(report), indent=2)
    write_text(out / "seeds_report.md", format_report(report))
    return report


def ablation_report(cfg: Any, seeds: Sequence[int], command: str) -> str:
    """Run :func:`agents.jax_ppo.ablate` and write ``OUTPUT_DIR/ablation.{json,md}``: env steps
    to P(success) >= 99 % at x1 (the program's validation) per variant and seed."""
    from agents import jax_ppo

    run_dir = Path(cfg.output_dir).resolve()
    run_dir.mkdir(parents=True, exist_ok=True)
    before = _load()
    out = jax_ppo.ablate(cfg, seeds)
    out.update(
        {
            "command": command,
            "load_average": {"before": before, "after": _load()},
            "train_args": dataclasses.asdict(cfg),
            "steps_per_seed": cfg.n_updates * cfg.batch_size,
            "lanes_steps_per_s": len(seeds)
            * len(out["variants"])
            * cfg.n_updates
            * cfg.batch_size
            / out["run_s"],
            "machine": _machine(),
        }
    )
    lines = [
        f"# What each part of the recipe adds ({cfg.env}, PPO on the JAX twin)",
        "",
        "```",
        command,
        "```",
        "",
        f"Every variant on seeds {list(seeds)}, {out['steps_per_seed']:,} env steps each, all "
        f"lanes in one program ({out['run_s']:.0f} s, compile {out['compile_s']:.0f} s, load "
        f"{out['load_average']['before']} -> {out['load_average']['after']}; {out['machine']}). "
        f"Steps to solve: the first in-program validation (200 VALIDATION scenarios at x1, every "
        f"{cfg.eval_every} updates) with {_success_words(cfg.env)} >= 99 %.",
        "",
        f"| variant | seeds solved | steps to solve per seed | best {_success_words(cfg.env)} "
        "x1 per seed | "
        "last mean Vk x1 [m/s] |",
        "|---|---|---|---|---|",
    ]
    for name, v in out["variants"].items():
        per = v["seeds"]
        solved = [r for r in per if r["steps_to_solve"] is not None]
        lines.append(
            f"| {name} | {len(solved)} of {len(per)} | "
            + ", ".join(f"{r['steps_to_solve']:,}" if r["steps_to_solve"] else "never" for r in per)
            + " | "
            + ", ".join(f"{100 * r['best_p_success_x1']:.1f} %" for r in per)
            + " | "
            + ", ".join(f"{r['final_mean_x1']:.1f}" for r in per)
            + " |"
        )
    text = "\n".join(lines) + "\n"
    write_json(run_dir / "ablation.json", strict_json(out), indent=2)
    write_text(run_dir / "ablation.md", text)
    return text


def _from_disk(seeds: Sequence[int], run_dir: Path) -> dict[str, Any]:
    from agents.jax_ppo import first_solved
    from agents.npz_policy import load_npz

    records = []
    for seed in seeds:
        seed_dir = run_dir / f"seed_{seed}"
        curve = json.loads((seed_dir / "curve.json").read_text())
        meta = load_npz(seed_dir / "policy.npz").meta
        records.append(
            {
                "seed": int(seed),
                "model": str(seed_dir / "policy.npz"),
                "timesteps": int(curve["steps"][-1]),
                "selected_at_steps": int(meta["selected_at_steps"]),
                "steps_to_solve": first_solved(curve),
                "curve": curve,
            }
        )
    scales = json.loads((run_dir / f"seed_{seeds[0]}" / "curve.json").read_text())["scales"]
    return {"records": records, "compile_s": math.nan, "run_s": math.nan, "scales": scales}


def _success_words(env_id: str) -> str:
    """What success is on ``env_id``, for the report's text."""
    return "P(success)" if "Planar" in env_id else "P(Vk <= 2)"


def _curve_summary(curve: Mapping[str, Any], scales: Sequence[float]) -> dict[str, Any]:
    p = np.asarray(curve.get("p_success", curve["p_soft_2"]))
    return {
        "steps": curve["steps"],
        **{f"p_success_x{s:g}": p[:, j].tolist() for j, s in enumerate(scales)},
        "mean_x1": np.asarray(curve["mean"])[:, 0].tolist(),
        "train_soft_rate": curve["train_soft_rate"],
    }


def _machine() -> str:
    import os

    import jax

    devices = jax.devices()
    return (
        f"{platform.machine()}, {os.cpu_count()} CPU cores, jax {jax.__version__} on "
        f"{len(devices)} {devices[0].platform} device{'s' if len(devices) > 1 else ''}"
    )


def format_report(report: Mapping[str, Any]) -> str:
    """The over-seeds report (:func:`softland.sweeps.format_seeds_report`) and the JAX figures."""
    from softland.sweeps import format_seeds_report

    s = report["solved"]
    single = report.get("single_seed_throughput") or {}
    lines = [
        format_seeds_report(report).rstrip(),
        "",
        f"## JAX ({report['env']}; {report['machine']})",
        "",
        f"- seeds that reached {_success_words(report['env'])} >= 99 % at x1 in the program's "
        "validation: "
        f"{len(s['seeds'])} of {len(report['seeds'])}; failed: {s['failed'] or 'none'}",
        f"- median time to solve over all {len(report['seeds'])} seeds (a seed that never solved "
        f"counts as never): {_num(s['median_time_to_solve_s']):.1f} s, at the single-seed "
        f"throughput; the seeds that solved took a median "
        f"{s['median_steps_to_solve'] or float('nan'):,.0f} env steps",
        f"- single-seed throughput, updates and validation included: "
        f"{single.get('steps_per_s', float('nan')):,.0f} env steps/s "
        f"(load {single.get('load_before')} -> {single.get('load_after')})",
        (
            f"- the {len(report['seeds'])} seeds in {len(report['parts'])} programs pooled by "
            "--merge: their rates added "
            if report.get("parts")
            else f"- all {len(report['seeds'])} seeds in one program: "
        )
        + f"{_num(report['all_seeds_steps_per_s']):,.0f} env steps/s; "
        + ("the longest program's " if report.get("parts") else "")
        + f"compile {_num(report['compile_s']):.0f} s, "
        f"run {_num(report['run_s']):.0f} s, command wall {_num(report['wall_time_s']):.0f} s "
        f"(load {report['load_average']['before']} -> {report['load_average']['after']})",
        "",
        "| seed | steps to solve | time to solve [s] | selected at steps | "
        f"validation {_success_words(report['env'])} x1 | x2 | x3 |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in report["per_seed"]:
        t, sc = r["time_to_solve"], r["scores"]
        solve = f"{t['timesteps']:,} | {t['wall_s']:.1f}" if t else "never | inf"
        lines.append(
            f"| {r['seed']} | {solve} | {r['selected_at_steps']:,} | "
            + " | ".join(f"{100 * sc[f'x{s:g}']['p_success']:.1f} %" for s in (1, 2, 3))
            + " |"
        )
    return "\n".join(lines) + "\n"


# -- shipping the median seed ---------------------------------------------------------------------


def ship(report: Mapping[str, Any], name: str, stem: str | None = None) -> dict[str, Any]:
    """Copy the median seed's policy to ``agents/pretrained/<stem>.npz``, score it on the TEST
    set and write its cards: ``<stem>.json`` and ``<stem>.md`` (:func:`agents.make_card.markdown`:
    the Hugging Face front matter, then the card)."""
    from agents import load
    from agents.make_card import (
        CHECK_EPISODES,
        check_figures,
        default_stem,
        markdown,
        median_seed,
        seed_keys,
        test_figures,
    )
    from agents.policy import PRETRAINED_DIR

    env_id = report["env"]
    stem = stem or default_stem(name, env_id)
    chosen, order = median_seed(report)
    dst = PRETRAINED_DIR / f"{stem}.npz"
    shutil.copyfile(chosen["model"], dst)
    policy = load(dst)
    figures = test_figures(policy, env_id=env_id)
    check = check_figures(policy, env_id=env_id)
    args = dict(report["train_args"])
    agg = report["aggregate"]
    card: dict[str, Any] = {
        "name": name,
        "env": env_id,
        "algo": "ppo",
        "trainer": "agents.jax_ppo (JAX, every seed in one vmapped program)",
        "file": f"{stem}.npz",
        "command": "\n".join([*report.get("part_commands", []), report["command"]]),
        "seed": int(chosen["seed"]),
        "n_envs": args["n_envs"],
        "total_timesteps": int(chosen["timesteps"]),
        "selected_model": "the best of the program's own validation (policy.npz)",
        "selected_at_timesteps": chosen.get("selected_at_steps"),
        "validation_at_selection": {k.lstrip("x"): v for k, v in chosen["scores"].items()},
        "wall_time_s": round(float(report["wall_time_s"]), 1),
        "imitation_wall_time_s": 0.0,
        "time_to_solve": chosen.get("time_to_solve"),
        "machine": report["machine"],
        "hyperparameters": {env_id: args},
        "action_transform": args["action_transform"],
        "warm_start": None,
        "test_set": {
            "split": "test",
            "episodes": 1000,
            "by_dispersion_scale": figures,
            "check": {"episodes": CHECK_EPISODES, "by_dispersion_scale": check},
        },
        "seeds": {
            "seeds": report["seeds"],
            "shipped_seed": int(chosen["seed"]),
            "why": f"the median seed by validation rank (best first: {order})",
            "evaluation": report["evaluation"],
            "method": report["method"],
            "wall_time_s": report.get("wall_time_s"),
            "backend": "jax",
            "workers": None,
            "aggregate": {k: agg[k] for k in seed_keys(env_id) if k in agg},
            "solved": report["solved"],
        },
        "notes": (
            "Trained by PPO from scratch (no imitation, no classical teacher) on the JAX twin "
            "(softland_env.jax), all seeds in one jit(vmap(train)) program; flown here by numpy "
            "alone (agents.npz_policy: the actor's arrays, float64 arithmetic). What makes it "
            f"learn: the {args['action_transform']} action transform, the engine off at the "
            "start (initial mean -1 on the engine command) and the env's potential-based "
            f"shaping (weight {args['shaping_weight']}), on a training env of "
            f"{args['dispersion_scale']}x the study's dispersion, fuel_penalty "
            f"{args['fuel_penalty']} per kg and bonus_speed_scale {args['bonus_speed_scale']} "
            f"m/s; entropy coefficient {args['ent_coef']}"
            + (
                f"; the touchdown penalties grown from 0 over the first {args['penalty_ramp']:g} "
                "of the run (penalty_ramp)"
                if "Planar" in env_id and args.get("penalty_ramp")
                else ""
            )
            + (
                f"; a training bonus of {args['success_bonus']:g} per touchdown meeting every "
                "success criterion"
                + (
                    f", the criteria tightened to {args.get('success_margin', 1.0):g} of the "
                    "env's limits (success_margin; the validation keeps the env's own)"
                    if float(args.get("success_margin", 1.0)) != 1.0
                    else ""
                )
                + " (success_bonus)"
                if float(args.get("success_bonus") or 0.0) > 0
                else ""
            )
            + (
                f"; the network sees the last {args['frame_stack']} observations side by side "
                "(frame_stack)"
                if int(args.get("frame_stack") or 1) > 1
                else ""
            )
            + (
                f"; the seeds trained in {len(report['parts'])} programs of the same settings, "
                "pooled into one report (--merge)"
                if report.get("parts")
                else ""
            )
            + ". Model selection on VALIDATION scenarios only; the test set is scored here, once."
        ),
    }
    (PRETRAINED_DIR / f"{stem}.json").write_text(json.dumps(strict_json(card), indent=2) + "\n")
    (PRETRAINED_DIR / f"{stem}.md").write_text(markdown(card))
    return card


__all__ = ["format_report", "main", "requested", "ship", "train_and_report"]
