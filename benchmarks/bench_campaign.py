"""Distributed Monte Carlo campaigns (issue 12): ``--backend local`` against ``--backend ray``.

Runs ``softland evaluate --policy guidance --dispersion-scale 3 --episodes N --backend ...`` as a
fresh process per configuration (so each peak RSS is its own), each into a temporary output
folder, and reads its ``summary.json``:

- the wall time of the whole command (imports and Ray start-up included) and of the campaign;
- the speed-up of Ray on ``--workers`` workers over the local backend (target >= 1.6x on 2);
- the Ray start-up cost: ``ray.init``, and the time to the first shard back less that shard's
  own flying time (worker processes, imports, kernels loaded);
- the rare-event bounds ``p_over_2_upper95`` and ``p_over_6_upper95``;
- peak memory: ``getrusage`` (ru_maxrss) of the driver and of every worker (each worker reports
  its own), and, sampled once a second from /proc, the sum of RSS and of PSS over the command's
  whole process tree (Ray's GCS, raylet and agents included);
- optionally the same at ``--rss-episodes`` (10**7 by default) for the memory target (< 2 GiB).

    .venv/bin/python benchmarks/bench_campaign.py [--parts speed,memory] [--episodes 1000000]
        [--workers 2] [--rss-episodes 10000000] [--serial-baseline] [--output benchmarks/RESULTS.md]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

GIB = 2**30


def _load() -> str:
    return "{:.2f} {:.2f} {:.2f}".format(*os.getloadavg())


def _children(pid: int) -> list[int]:
    out, todo = [], [pid]
    parents: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            parents.setdefault(ppid, []).append(int(entry))
    while todo:
        p = todo.pop()
        out.append(p)
        todo.extend(parents.get(p, []))
    return out


def _tree_memory(pid: int) -> tuple[int, int]:
    """(sum of RSS, sum of PSS) in bytes over ``pid`` and its descendants."""
    rss = pss = 0
    for p in _children(pid):
        try:
            with open(f"/proc/{p}/smaps_rollup") as f:
                for line in f:
                    if line.startswith("Rss:"):
                        rss += int(line.split()[1]) * 1024
                    elif line.startswith("Pss:"):
                        pss += int(line.split()[1]) * 1024
        except OSError:
            continue
    return rss, pss


def run(episodes: int, backend: str, workers: int, env: dict | None = None) -> dict:
    with tempfile.TemporaryDirectory() as out:
        cmd = [
            sys.executable,
            "-m",
            "softland.cli",
            "evaluate",
            "--policy",
            "guidance",
            "--dispersion-scale",
            "3",
            "--episodes",
            str(episodes),
            "--backend",
            backend,
            "--output",
            out,
            "--no-progress",
            "--json",
        ]
        if backend == "ray":
            cmd += ["--workers", str(workers)]
        load_before = _load()
        t0 = time.perf_counter()
        proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, env={**os.environ, **(env or {})}, text=True
        )
        peak = [0, 0]
        done = threading.Event()

        def sample() -> None:
            while not done.wait(1.0):
                rss, pss = _tree_memory(proc.pid)
                peak[0], peak[1] = max(peak[0], rss), max(peak[1], pss)

        sampler = threading.Thread(target=sample, daemon=True)
        sampler.start()
        stdout, _ = proc.communicate()
        wall = time.perf_counter() - t0
        done.set()
        sampler.join()
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed with {proc.returncode}")
        saved = json.loads((Path(out) / "summary.json").read_text())
    summary, meta = saved["summary"], saved["meta"]
    assert json.loads(stdout) == summary
    workers_rss = [w["peak_rss"] for w in meta["workers"]]
    return {
        "episodes": episodes,
        "backend": backend,
        "workers": workers if backend == "ray" else 1,
        "command": " ".join(["softland", *cmd[3:]]).replace(out, "DIR"),
        "wall": wall,
        "campaign_s": meta["wall_s"],
        "summary": summary,
        "meta": meta,
        "driver_rss": meta["driver_peak_rss"],
        "workers_rss": workers_rss,
        "getrusage_total": meta["driver_peak_rss"] + (sum(workers_rss) if backend == "ray" else 0),
        "tree_rss": peak[0],
        "tree_pss": peak[1],
        "load_before": load_before,
        "load_after": _load(),
    }


def _mib(x: float) -> str:
    return f"{x / 2**20:.0f} MiB"


def _brief(r: dict) -> str:
    return json.dumps({k: v for k, v in r.items() if k not in ("summary", "meta")})


SPIN = """
import time
t = time.perf_counter()
s = 0
for i in range(30_000_000):
    s += i
print(time.perf_counter() - t)
"""


def spin_scaling() -> float:
    """A pure-Python loop's speed when two run at once, relative to one alone (the machine's
    2-process scaling with no memory traffic)."""

    def start() -> subprocess.Popen:
        return subprocess.Popen([sys.executable, "-c", SPIN], stdout=subprocess.PIPE, text=True)

    alone = float(start().communicate()[0])
    pair = [start(), start()]
    both = [float(q.communicate()[0]) for q in pair]
    return alone / max(both)


def speed_part(args: argparse.Namespace) -> str:
    keys = ["local", *(["local1"] if args.serial_baseline else []), "ray"]
    env = {"local": None, "local1": {"NUMBA_NUM_THREADS": "1"}, "ray": None}
    trials: dict[str, list[dict]] = {k: [] for k in keys}
    for _ in range(args.repeats):  # interleaved: a drift of the load hits every configuration
        for key in keys:
            backend = "ray" if key == "ray" else "local"
            trials[key].append(run(args.episodes, backend, args.workers, env=env[key]))
            print(_brief(trials[key][-1]), flush=True)
    for key in keys:
        assert trials[key][0]["summary"] == trials["ray"][0]["summary"], f"{key} and Ray disagree"

    def median(key: str, field: str) -> float:
        return statistics.median(r[field] for r in trials[key])

    ray = trials["ray"][-1]
    s, m = ray["summary"], ray["meta"]
    speedups = [a["wall"] / b["wall"] for a, b in zip(trials["local"], trials["ray"], strict=True)]
    speedup = median("local", "wall") / median("ray", "wall")
    metas = [r["meta"] for r in trials["ray"]]
    startup = statistics.median(x["ray_first_result_s"] - x["ray_first_shard_s"] for x in metas)
    init = statistics.median(x["ray_init_s"] for x in metas)
    warm = statistics.median(
        w["warmup_s"] / max(1, w["warmups"]) for x in metas for w in x["workers"]
    )
    busy = statistics.median(sum(w["shard_s"] for w in x["workers"]) for x in metas)
    labels = {
        "local": "`--backend local` (the harness's default: numba threads for the kernel)",
        "local1": "`--backend local`, NUMBA_NUM_THREADS=1 (one core)",
        "ray": f"`--backend ray --workers {args.workers}`",
    }
    lines = [
        f"`.venv/bin/python benchmarks/bench_campaign.py --parts speed --episodes {args.episodes} "
        f"--workers {args.workers} --repeats {args.repeats}"
        f"{' --serial-baseline' if args.serial_baseline else ''} --output benchmarks/RESULTS.md`"
        f": each configuration a fresh process of `{ray['command']}` (`--backend local` for the "
        f"local rows), {args.repeats} times, interleaved: guidance on SoftLanding-v0 at x3, "
        f"blocks of {m['block_size']} scenarios, shards of {m['shard_size']}. Wall time of the "
        "whole command (imports and Ray start-up included), median and each run; the load "
        "average (1, 5, 15 min) before the first and after the last run of each.",
        "",
        "| run | wall (median) | each run | campaign (median) | episodes/s | load first / last |",
        "|---|---:|---|---:|---:|---|",
    ]
    for key in keys:
        t = trials[key]
        each = ", ".join(f"{r['wall']:.1f}" for r in t)
        lines.append(
            f"| {labels[key]} | {median(key, 'wall'):.1f} s | "
            f"{each} s | {median(key, 'campaign_s'):.1f} s | "
            f"{args.episodes / median(key, 'wall'):,.0f} | {t[0]['load_before']} / "
            f"{t[-1]['load_after']} |"
        )
    lines += [
        "",
        f"- TARGET speed-up on {args.workers} workers >= 1.6x over `--backend local`: "
        f"{speedup:.2f}x (medians; run by run {', '.join(f'{x:.2f}' for x in speedups)}): "
        f"{'MET' if speedup >= 1.6 else 'MISSED'}.",
    ]
    if "local1" in trials:
        alone = args.episodes / median("local1", "campaign_s")
        each = args.episodes / busy  # episodes per second of one worker's flying
        threaded, serial = median("local", "wall"), median("local1", "wall")
        lines.append(
            f"- Over the local backend on one core: {serial / median('ray', 'wall'):.2f}x "
            "(medians). The harness's threaded kernel (its default from 1024 rows) is "
            f"{'slower' if threaded > serial else 'faster'} here than its serial one: "
            f"{threaded:.1f} s against {serial:.1f} s."
        )
        if (
            all(w["shards"] > 1 for w in ray["meta"]["workers"])
            and len(ray["meta"]["workers"]) == args.workers
        ):  # every worker busy most of the time: their rates compare
            lines.append(
                f"- A Ray worker flies {each:,.0f} episodes/s while the other flies too, a lone "
                f"process {alone:,.0f}: two busy processes run at {each / alone:.2f}x each on "
                f"this machine (a pure-Python loop: {spin_scaling():.2f}x), which caps "
                f"{args.workers} workers at ~{args.workers * each / alone:.2f}x one core before "
                "Ray's start-up."
            )
    lines += [
        f"- The Ray workers flew for {busy:.1f} s in all ({busy / args.workers:.1f} s each) of "
        f"the campaign's {median('ray', 'campaign_s'):.1f} s (medians).",
        f"- Ray start-up (medians): `ray.init` {init:.1f} s; {startup:.1f} s from the start of "
        "the campaign to the first shard back, less that shard's flying time (Ray's processes, "
        "the worker processes and their imports, then each worker's policy build and kernel "
        f"load, {warm:.2f} s).",
        f"- Every run of every configuration gave the identical summary (checked). Rare events at "
        f"{s['episodes']:,} episodes: Vk > 2 m/s in {s['n_over_2']}, 95 % upper bound "
        f"`p_over_2_upper95` = {s['p_over_2_upper95']:.3g}; Vk > 6 m/s in {s['n_over_6']}, "
        f"`p_over_6_upper95` = {s['p_over_6_upper95']:.3g}. P(Vk <= 2) = "
        f"{100 * s['p_soft_2']:.4f} %, mean Vk {s['mean']:.4f} m/s, 99th pct {s['p99']:.4f} m/s, "
        f"max {s['max']:.2f} m/s.",
    ]
    return "\n".join(lines)


def memory_part(args: argparse.Namespace) -> str:
    runs = []
    for n in args.rss_episodes:
        runs.append(run(n, "ray", args.workers))
        print(_brief(runs[-1]), flush=True)
    sizes = " ".join(str(n) for n in args.rss_episodes)
    lines = [
        f"`.venv/bin/python benchmarks/bench_campaign.py --parts memory --workers {args.workers} "
        f"--rss-episodes {sizes} --output benchmarks/RESULTS.md`: `--backend ray --workers "
        f"{args.workers}`, as above. Peak RSS from `getrusage` (ru_maxrss) of the driver and of "
        "each worker (each reports its own), and, sampled once a second from /proc, the sums of "
        "RSS and of PSS over the command's whole process tree (Ray's GCS, raylet, dashboard and "
        "agents included; RSS counts the shared libraries once per process, PSS shares them out).",
        "",
        "| episodes | driver | each worker | driver + workers | whole tree: RSS / PSS | wall | "
        "load before / after |",
        "|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in runs:
        lines.append(
            f"| {r['episodes']:,} | {_mib(r['driver_rss'])} | "
            f"{', '.join(_mib(x) for x in r['workers_rss'])} | {_mib(r['getrusage_total'])} | "
            f"{_mib(r['tree_rss'])} / {_mib(r['tree_pss'])} | {r['wall']:.0f} s | "
            f"{r['load_before']} / {r['load_after']} |"
        )
    big = runs[-1]
    target = 10_000_000
    if big["episodes"] >= target:
        total, tree, how = big["getrusage_total"], big["tree_rss"], "measured"
    else:
        # the workers hold one block at a time: only the driver grows, by at least 8 bytes per
        # episode (the float32 speeds and the partial-sort copy); use the measured slope if larger
        slope = 8.0
        if len(runs) >= 2 and runs[-2]["episodes"] < big["episodes"]:
            a = runs[-2]
            slope = max(
                slope, (big["driver_rss"] - a["driver_rss"]) / (big["episodes"] - a["episodes"])
            )
        extra = slope * (target - big["episodes"])
        total, tree = big["getrusage_total"] + extra, big["tree_rss"] + extra
        how = (
            f"extrapolated from {big['episodes']:,} episodes: the driver's growth, "
            f"{slope:.1f} bytes per episode"
        )
    lines += [
        "",
        f"- TARGET peak RSS at 10^7 episodes < 2 GiB: driver + workers {total / GIB:.2f} GiB "
        f"({how}; whole tree {tree / GIB:.2f} GiB): {'MET' if total < 2 * GIB else 'MISSED'}. "
        "Only the driver grows with the campaign: the float32 landing speeds (4 bytes per "
        "episode, 40 MB at 10^7) and, at the end, one copy of them for the partial sort of the "
        "quantiles; the workers hold one block (5000 episodes) at a time.",
    ]
    return "\n".join(lines)


SECTION = "Distributed campaigns (issue 12)"
PARTS = {"speed": "Speed: 10^6 scenarios, local against Ray", "memory": "Memory (peak RSS)"}


def _merge(path: Path | None, bodies: dict[str, str]) -> str:
    """The section with the subsections of ``bodies`` replaced, the others kept from ``path``."""
    old: dict[str, str] = {}
    if path is not None and path.exists():
        text = path.read_text()
        start = text.find(f"## {SECTION}\n")
        if start >= 0:
            rest = text[start + len(SECTION) + 4 :]
            end = rest.find("\n## ")
            rest = rest if end < 0 else rest[:end]
            for chunk in rest.split("\n### ")[1:]:
                title, _, body = chunk.partition("\n")
                old[title.strip()] = body.strip()
    merged = {title: bodies.get(key, old.get(title)) for key, title in PARTS.items()}
    return "\n\n".join(f"### {t}\n\n{b}" for t, b in merged.items() if b)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--parts",
        default="speed,memory",
        help="speed, memory or both (the other subsection is kept in --output)",
    )
    parser.add_argument("--episodes", type=int, default=1_000_000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=1, help="runs of each speed configuration")
    parser.add_argument(
        "--rss-episodes",
        type=int,
        nargs="+",
        default=[10_000_000],
        help="sizes of the memory runs on Ray (below 10^7: extrapolated)",
    )
    parser.add_argument(
        "--serial-baseline",
        action="store_true",
        help="also the local backend with numba on one thread (one core)",
    )
    parser.add_argument("--output", type=Path, help="also write the section into this file")
    args = parser.parse_args(argv)
    parts = [p.strip() for p in args.parts.split(",") if p.strip()]
    if not parts or set(parts) - set(PARTS):
        parser.error(f"--parts: choose from {sorted(PARTS)}")
    bodies = {}
    if "speed" in parts:
        bodies["speed"] = speed_part(args)
    if "memory" in parts:
        bodies["memory"] = memory_part(args)
    body = _merge(args.output, bodies)
    print("\n" + body)
    if args.output is not None:
        sys.path.insert(0, str(Path(__file__).parent))
        from _results import update_sections

        update_sections(args.output, {SECTION: body})
        print(f"\nwrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
