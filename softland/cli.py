"""The ``softland`` command line: evaluate, reproduce, leaderboard, reference, record, train,
tune.

User errors (unknown policy, bad file, bad argument) print one line on stderr and exit with code 2,
without a traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import sys
from pathlib import Path
from typing import Any

from softland_env import ENV_ID, env_params, family_of_id
from softland_env.family import env_ids
from softland_env.io import strict_json


class UserError(Exception):
    """A mistake in the command's input: reported without a traceback."""


def _json_default(x: Any) -> Any:
    if hasattr(x, "item"):
        return x.item()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


#: Per command, the options that change what it writes, in the order the files name them, and
#: the words always named after them. A result file names the command that made it by these alone
#: (:func:`canonical_command`), not by the command line typed: running it again with the options in
#: another order, another --output-dir or the progress bar on rewrites the same bytes. The
#: leaderboard's files have always named ``softland leaderboard --no-progress`` (the committed
#: results/ were made so), which the suffix keeps.
OUTPUT_OPTIONS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "leaderboard": (
        ("episodes", "scales", "no_agents", "policy", "env", "no_frontier"),
        ("--no-progress",),
    ),
    "reproduce": (("episodes", "seed"), ()),
}


def _option_words(option: str, value: Any) -> list[str]:
    flag = "--" + option.replace("_", "-")
    if isinstance(value, bool):
        return [flag] if value else []
    if option in ("policy", "env"):  # repeated: --policy A --policy B
        return [w for v in value for w in (flag, str(v))]
    if isinstance(value, (list, tuple)):
        return [flag, *(f"{v:g}" if isinstance(v, float) else str(v) for v in value)]
    return [flag, f"{value:g}" if isinstance(value, float) else str(value)]


def canonical_command(parser: argparse.ArgumentParser, args: argparse.Namespace) -> str:
    """The command a result file names: ``softland <command>``, then the options of
    :data:`OUTPUT_OPTIONS` that differ from their defaults, in that order, then the fixed suffix."""
    options, suffix = OUTPUT_OPTIONS[args.command]
    defaults = parser.parse_args([args.command]) if args.command != "evaluate" else None
    words = ["softland", args.command]
    for option in options:
        value = getattr(args, option)
        if value is None or (defaults is not None and value == getattr(defaults, option)):
            continue
        if option == "env" and list(value) == list(env_ids()):  # every env: the default
            continue
        words += _option_words(option, value)
    return " ".join(shlex.quote(w) for w in [*words, *suffix])


def _check_output_dir(path: str | None, option: str) -> None:
    """Fail before any work if ``path`` (a folder to create or fill) is a file or lies under one."""
    if not path:
        return
    p = Path(path)
    for part in (p, *p.parents):
        if part.exists() and not part.is_dir():
            raise UserError(f"{option} {path!r}: {str(part)!r} is a file, not a folder")


def _check_seed(seed: int | None) -> None:
    if seed is not None and seed < 0:
        raise UserError(f"--seed must be >= 0, got {seed}")


def cmd_evaluate(args: argparse.Namespace) -> int:
    """``softland evaluate``: one batch on a :class:`softland_env.harness.ScenarioSet` of the env
    (or a scenario file), scored with the env's fuel bounds (zero-speed and same-speed) where its
    family has one: the summary the leaderboard ranks, ``p_success`` and
    ``fuel_same_speed_ratio`` included."""
    from softland.registry import make_policy
    from softland_env.harness import ScenarioSet, evaluate, load_scenario_file

    if args.episodes < 1:
        raise UserError(f"--episodes must be >= 1, got {args.episodes}")
    _check_seed(args.seed)
    _check_output_dir(args.output, "--output")
    _check_seed(args.noise_seed)
    if args.backend is not None:
        return cmd_campaign(args)
    for option in ("workers", "address", "shard_size", "max_retries"):
        if getattr(args, option) is not None:
            raise UserError(f"--{option.replace('_', '-')} needs --backend local or ray")
    if args.resume or args.fuel_bound:
        flag = "--resume" if args.resume else "--fuel-bound"
        raise UserError(f"{flag} needs --backend local or ray")
    family = family_of_id(args.env)
    progress = not args.json and not args.no_progress
    if args.scenario_file:
        params = env_params(args.env)
        scenarios = load_scenario_file(args.scenario_file, family)
        policy = make_policy(args.policy, params, env_id=args.env)
        bound = family.fuel_bound(params, scenarios)[0] if family.fuel_bound else None
        result = evaluate(
            policy,
            scenarios,
            env_id=args.env,
            fuel_bound=bound,
            same_speed_bound=True,
            noise_seed=args.noise_seed,
            progress=progress,
        )
    else:
        scenario_set = ScenarioSet(
            args.env,
            args.episodes,
            args.split,
            seed=args.seed,
            dispersion_scale=args.dispersion_scale,
            noise_seed=args.noise_seed,
        )
        scenario_set.scenarios  # noqa: B018  # a bad dispersion raises here, before any work
        policy = make_policy(args.policy, scenario_set.params, env_id=args.env)
        result = scenario_set.evaluate(policy, progress=progress)
    result.meta.update(
        {
            "policy": args.policy,
            "env": args.env,
            "split": args.split,
            "seed": args.seed,
            "dispersion_scale": args.dispersion_scale,
            "scenario_file": args.scenario_file,
        }
    )
    if args.output:
        result.save(
            args.output,
            name=Path(args.policy).stem if args.policy.endswith(".zip") else args.policy,
        )
    s = result.summary
    if args.json:
        print(json.dumps(strict_json(s), default=_json_default))
    else:
        print(_summary_text(args.policy, s, family))
    return 0


def _summary_text(policy: str, s: dict[str, Any], family: Any) -> str:
    """The summary of ``softland evaluate`` as a few lines of text."""
    from softland_env.summary import stats_of

    lines = [f"policy {policy}: {s['episodes']} episodes ({s['landed']} landed)"]
    if s["landed"]:
        lines.append(
            f"  landing speed: mean {s['mean']:.3f} m/s (95 % CI {s['mean_ci95'][0]:.3f}-"
            f"{s['mean_ci95'][1]:.3f}), std {s['std']:.3f}, skewness {s['skewness']:.3f}, "
            f"excess kurtosis {s['excess_kurtosis']:.3f}, 99th pct {s['p99']:.3f}"
        )
    for stat in stats_of(family):
        if stat.reduce != "rate":
            lines.append(f"  {stat.doc}: {s[stat.key]:.4g}")
            continue
        lo, hi = s[stat.key + "_ci95"]
        if stat.key == "p_success":
            label = "P(success)"
        elif "<=" in stat.column and stat.column.startswith("landing_speed"):
            label = f"P(Vk <= {stat.column.partition('<=')[2]} m/s)"
        else:
            label = stat.key
        lines.append(
            f"  {label}: {100 * s[stat.key]:.2f} % (95 % CI {100 * lo:.2f}-{100 * hi:.2f})"
        )
    fuel = f"  fuel: mean {s['fuel_mean']:.1f} kg, max {s['fuel_max']:.1f} kg"
    if "fuel_bound_ratio" in s:
        fuel += f", {s['fuel_bound_ratio']:.4f} x the perfect-knowledge bound"
    lines.append(fuel)
    if "fuel_same_speed_ratio" in s:
        lines.append(
            f"  fuel at equal landing speed: {s['fuel_same_speed_ratio']:.4f} x the bound of a "
            "touchdown at the speed reached"
        )
    return "\n".join(lines)


def cmd_campaign(args: argparse.Namespace) -> int:
    """``softland evaluate --backend local|ray``: a streamed, resumable Monte Carlo campaign
    (softland.campaign); the summary adds the rare-event bounds."""
    from softland.campaign import (
        DEFAULT_MAX_RETRIES,
        DEFAULT_SHARD_SIZE,
        CampaignError,
        run_campaign,
    )

    if args.scenario_file:
        raise UserError("--scenario-file runs one batch: leave out --backend")
    if args.resume and not args.output:
        raise UserError("--resume needs --output (the campaign's folder)")
    try:
        result = run_campaign(
            args.policy,
            args.env,
            args.episodes,
            split=args.split,
            seed=args.seed,
            dispersion_scale=args.dispersion_scale,
            noise_seed=args.noise_seed,
            backend=args.backend,
            workers=args.workers,
            address=args.address,
            output_dir=args.output,
            resume=args.resume,
            shard_size=args.shard_size or DEFAULT_SHARD_SIZE,
            fuel_bound=args.fuel_bound,
            max_retries=DEFAULT_MAX_RETRIES if args.max_retries is None else args.max_retries,
            progress=not args.json and not args.no_progress,
        )
    except CampaignError as exc:
        raise UserError(str(exc)) from None
    except KeyboardInterrupt:
        where = f"; the finished shards are in {args.output}: rerun with --resume"
        print(f"softland evaluate: interrupted{where if args.output else ''}", file=sys.stderr)
        return 130
    s = result.summary
    assert s is not None
    if args.json:
        print(json.dumps(strict_json(s), default=_json_default))
        return 0
    m = result.meta
    print(
        f"policy {args.policy}: {s['episodes']} episodes ({m['backend']}, {m['shards']} shards, "
        f"{m['shards_resumed']} resumed, {m['wall_s']:.1f} s)"
    )
    print(
        f"  landing speed: mean {s['mean']:.4f} m/s (95 % CI {s['mean_ci95'][0]:.4f}-"
        f"{s['mean_ci95'][1]:.4f}), std {s['std']:.4f}, 99th pct {s['p99']:.4f}, "
        f"max {s['max']:.3f}"
    )
    from softland.campaign import rare_event_name
    from softland_env.summary import stats_of

    for stat in stats_of(family_of_id(args.env)):
        if stat.reduce != "rate":
            continue
        name = rare_event_name(stat.key)
        if name.startswith("over_"):
            label = f"P(Vk > {name.removeprefix('over_')} m/s)"
        else:
            label = f"P({name.replace('_', ' ')})"
        print(
            f"  {label}: {s[f'n_{name}']} of {s['episodes']} "
            f"({s[f'p_{name}']:.3g}); 95 % upper bound {s[f'p_{name}_upper95']:.3g}"
        )
    fuel = f"  fuel: mean {s['fuel_mean']:.1f} kg, max {s['fuel_max']:.1f} kg"
    if "fuel_bound_ratio" in s:
        fuel += f", {s['fuel_bound_ratio']:.4f} x the perfect-knowledge bound"
    print(fuel)
    if "fuel_same_speed_ratio" in s:
        print(
            f"  fuel at equal landing speed: {s['fuel_same_speed_ratio']:.4f} x the bound of a "
            "touchdown at the speed reached"
        )
    if args.output:
        print(f"  wrote {Path(args.output) / 'summary.json'}")
    return 0


def cmd_reproduce(args: argparse.Namespace, command: str) -> int:
    from softland.reproduction import format_report, format_table, reproduce, write_figures
    from softland_env.io import write_text
    from softland_env.params import EnvParams

    _check_seed(args.seed)
    if not args.no_report:
        _check_output_dir(str(Path(args.report).parent), "--report")
        _check_output_dir(args.figures_dir, "--figures-dir")
    stage = EnvParams()
    rep = reproduce(episodes=args.episodes, seed=args.seed, stage=stage)
    if args.json:
        print(json.dumps(strict_json(rep.in_cycle), default=_json_default))
    else:
        print(format_table(rep))
    if not args.no_report:
        report = Path(args.report)
        figures = Path(args.figures_dir)
        write_figures(rep, stage, figures)
        try:
            rel = str(figures.resolve().relative_to(report.resolve().parent))
        except ValueError:
            rel = str(figures.resolve())
        write_text(report, format_report(rep, command, rel))
        if not args.json:
            print(f"\nwrote {report} and figures in {figures}/")
    return 0


def cmd_leaderboard(args: argparse.Namespace, command: str) -> int:
    from softland.leaderboard import leaderboard_sections, terminal_table, write_outputs

    for path in args.policy or []:
        if not Path(path).exists():
            raise UserError(f"--policy {path!r}: no such file")
    _check_output_dir(args.output_dir, "--output-dir")
    if args.workers is not None and args.workers < 1:
        raise UserError(f"--workers must be >= 1, got {args.workers}")
    scales = tuple(args.scales)
    workers = args.workers if args.workers is not None else (os.cpu_count() or 1)
    computed = leaderboard_sections(
        list(args.env),
        workers=workers,
        progress=not args.no_progress,
        episodes=args.episodes,
        scales=scales,
        extra_paths=args.policy,
        include_agents=not args.no_agents,
        frontier=not args.no_frontier,
    )
    sections = {}
    frontiers = {}
    for env_id, (ranked, frontier) in computed.items():
        if not ranked:  # a registered env no baseline, agent or --policy flies: no section
            print(f"softland leaderboard: no policy for {env_id}; left out", file=sys.stderr)
            continue
        sections[env_id] = ranked
        if frontier is not None:
            frontiers[env_id] = frontier
    if not sections:
        raise UserError("no policy to rank in any of the envs asked for")
    paths = write_outputs(sections, scales, args.output_dir, args.episodes, command, frontiers)
    for env_id, entries in sections.items():
        print(f"\n{env_id}\n" + terminal_table(entries, scales, env_id))
    # where the main job's time goes: each policy's flights at every scale, then the frontier
    for env_id, entries in sections.items():
        costs = sorted(((e.seconds, e.name) for e in entries if e.seconds > 0), reverse=True)
        spent = ", ".join(f"{name} {sec:.1f}" for sec, name in costs)
        frontier = frontiers.get(env_id)
        extra = f"; frontier {frontier.seconds:.1f}" if frontier is not None else ""
        print(f"{env_id} seconds: {spent}{extra}", file=sys.stderr)
    print("\nwrote " + ", ".join(str(p) for p in paths.values()))
    return 0


def _policy_help() -> str:
    """The --policy help, from the policy registry: every family's baselines by name."""
    from softland import registry

    by_family: dict[str, list[str]] = {}
    for spec in registry.BASELINE_SPECS:
        if spec.evaluable:
            by_family.setdefault(spec.family or "any", []).append(spec.name)
    baselines = "; ".join(f"{fam}: {', '.join(names)}" for fam, names in by_family.items())
    return (
        f"a baseline ({baselines}), a shipped agent of the env (ppo, sac, ...; NAME@ENV for "
        "one trained for another env of its family), MODULE:FACTORY (a function of the env's "
        "settings returning a policy), or the path of a saved SB3 model"
    )


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="softland", description="SoftLanding-v0: rocket soft-landing benchmark"
    )
    sub = parser.add_subparsers(dest="command", required=True)

    ev = sub.add_parser("evaluate", help="score one policy on a fixed scenario set")
    ev.add_argument(
        "--policy",
        required=True,
        help=_policy_help(),
    )
    ev.add_argument("--episodes", type=int, default=1000, help="scenarios flown (default 1000)")
    ev.add_argument("--seed", type=int, default=None, help="scenario seed (default: the split's)")
    ev.add_argument(
        "--split",
        choices=("test", "validation"),
        default="test",
        help="scenario set: test (report on it) or validation (tune on it); default test",
    )
    ev.add_argument(
        "--dispersion-scale",
        type=float,
        default=1.0,
        help="the study's dispersions times this (default 1)",
    )
    ev.add_argument("--scenario-file", help="JSON list of scenarios in the env's format")
    ev.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    ev.add_argument("--output", help="folder for the per-episode CSV and the summary JSON")
    ev.add_argument("--no-progress", action="store_true", help="no progress bar")
    ev.add_argument(
        "--env",
        choices=env_ids(),  # every id registered by now, a family imported after softland too
        default=ENV_ID,
        help="the env (its settings and scenario dispersion; default %(default)s)",
    )
    ev.add_argument(
        "--noise-seed",
        type=int,
        default=0,
        help="with noisy sensors, episode i flies the noise of seed noise-seed + i",
    )
    cg = ev.add_argument_group(
        "campaigns",
        "streamed, resumable Monte Carlo campaigns (docs/distributed.md); "
        "scenario i depends only on the split or seed, i and the dispersion",
    )
    cg.add_argument(
        "--backend",
        choices=("local", "ray"),
        default=None,
        help="run as a campaign in this process (local) or on Ray workers (ray)",
    )
    cg.add_argument(
        "--workers",
        type=int,
        default=None,
        help="Ray: shards at once (default: every CPU of the local or given cluster)",
    )
    cg.add_argument(
        "--address",
        default=None,
        help="Ray: join this cluster (auto, HOST:6379, ray://HOST:10001) instead of "
        "starting a local one",
    )
    cg.add_argument(
        "--resume",
        action="store_true",
        help="reuse the finished shards in --output (same campaign definition)",
    )
    cg.add_argument(
        "--shard-size",
        type=int,
        default=None,
        help="episodes per shard, a multiple of 5000 (default 50000; no effect on the numbers)",
    )
    cg.add_argument(
        "--fuel-bound",
        action="store_true",
        help="also compute the fuel bounds per scenario, at 0 m/s and at the landing speed "
        "reached (fuel_bound_ratio, fuel_same_speed_ratio; ~2 ms each)",
    )
    cg.add_argument(
        "--max-retries",
        type=int,
        default=None,
        help="Ray: re-runs of a shard whose worker died (default 3)",
    )

    rp = sub.add_parser("reproduce", help="the study's cases 1-3, table, figures and report")
    rp.add_argument("--episodes", type=int, default=1000, help="scenarios per case (default 1000)")
    rp.add_argument(
        "--seed", type=int, default=None, help="scenario seed (default: the test set's)"
    )
    rp.add_argument("--json", action="store_true", help="print the table as one JSON object")
    rp.add_argument("--report", default="docs/reproduction.md", help="the report written")
    rp.add_argument("--figures-dir", default="docs/figures", help="where its figures go")
    rp.add_argument("--no-report", action="store_true", help="print only; write no files")

    lb = sub.add_parser("leaderboard", help="every policy on the test set at x1, x2, x3 dispersion")
    lb.add_argument(
        "--episodes",
        type=int,
        default=1000,
        help="test scenarios per dispersion level and env (default 1000; the costly laws fly the "
        "first 100 of them)",
    )
    lb.add_argument(
        "--scales",
        type=float,
        nargs="+",
        default=[1.0, 2.0, 3.0],
        help="dispersion levels (default 1 2 3)",
    )
    lb.add_argument("--policy", action="append", help="also rank this saved SB3 model (.zip)")
    lb.add_argument("--output-dir", default="results", help="where the files go (default results)")
    lb.add_argument("--no-agents", action="store_true", help="leave out the pretrained agents")
    lb.add_argument("--no-progress", action="store_true", help="no progress bar")
    lb.add_argument(
        "--workers",
        type=int,
        default=None,
        help="processes the envs' rankings and frontiers are spread over, a job each (default: "
        "one per CPU core; 1: all in this process; the files are the same)",
    )
    lb.add_argument(
        "--no-frontier",
        action="store_true",
        help="skip the guidance's fuel-versus-safety frontier (validation set)",
    )
    lb.add_argument(
        "--env",
        action="append",
        choices=env_ids(),
        default=None,
        help="an env to rank (repeatable; default: all of them)",
    )
    from softland import frontier, record
    from softland import reference as reference_command

    record.add_parser(sub)
    reference_command.add_parser(sub)
    frontier.add_parser(sub)

    sub.add_parser(
        "train",
        help="train an SB3 agent, or several seeds with a report over them "
        "(see softland train --help)",
        add_help=False,
    )
    sub.add_parser(
        "tune",
        help="hyperparameter search: Optuna TPE on Ray Tune (see softland tune --help)",
        add_help=False,
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] in ("train", "tune"):
        try:
            import agents.train  # noqa: F401
            from softland.sweeps import train_main, tune_main
        except ImportError as exc:
            print(
                f"softland {argv[0]}: needs the training extras ({exc}): "
                "pip install 'softland[train]'",
                file=sys.stderr,
            )
            return 2
        if argv[0] == "train":
            from softland import jax_train

            if jax_train.requested(argv[1:]):  # PPO on the JAX twin, every seed in one program
                return int(jax_train.main(argv[1:]) or 0)
        return int((train_main if argv[0] == "train" else tune_main)(argv[1:]) or 0)
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "leaderboard" and args.env is None:
        args.env = list(env_ids())
    try:
        if args.command == "evaluate":
            return cmd_evaluate(args)
        if args.command == "reproduce":
            return cmd_reproduce(args, canonical_command(parser, args))
        if args.command == "leaderboard":
            return cmd_leaderboard(args, canonical_command(parser, args))
        if args.command == "record":
            from softland import record

            return record.run(args)
        if args.command == "reference":
            from softland import reference as reference_command

            return reference_command.run(args)
        if args.command == "frontier":
            from softland import frontier

            return frontier.run(args)
    except (UserError, ValueError, OSError) as exc:  # OSError: a path that cannot be written
        print(f"softland {args.command}: error: {exc}", file=sys.stderr)
        return 2
    parser.error(f"unknown command {args.command!r}")
    return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
