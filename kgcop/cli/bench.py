"""``kgcop bench [--quick] [--out FILE.json] [--sizes 100,1000,10000,100000] [--scenarios exp1,...] [--max-ticks N]
[--sections ticks,scaling,mpc,sparql] [--markdown FILE.md]``.

Runs the benchmark suite of :mod:`kgcop.tools.bench`, prints its tables and the targets (PASS / MISS / NOT RUN)
and writes the JSON report (``--out``) and a Markdown rendering (``--markdown``). Progress goes to stderr.

Exit codes: 0 the benchmark ran (a missed target is a finding, reported, not an error); 1 the SPARQL
engines returned different results (a correctness problem), or ``--scenarios`` names no bundled scenario;
2 malformed arguments.
"""
from __future__ import annotations

import argparse
import shlex
from pathlib import Path

from kgcop.errors import EXIT_INVALID, EXIT_OK, InvalidInput


def _sizes(text: str) -> list[int]:
    try:
        sizes = [int(t.replace("_", "")) for t in text.split(",") if t.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give comma-separated integers, e.g. 100,1000,10000") from None
    if not sizes or any(n < 8 for n in sizes):
        raise argparse.ArgumentTypeError("every size must be an integer >= 8 (static SAs)")
    return sizes


def _positive(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if n < 1:
        raise argparse.ArgumentTypeError("must be >= 1")
    return n


def _list(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``kgcop bench``."""
    p.add_argument("--quick", action="store_true",
                   help="short run (< 3 min): sizes 100,1000, fewer repeats, at most 200 ticks per scenario")
    p.add_argument("--out", type=Path, help="write the JSON report to this file")
    p.add_argument("--markdown", type=Path, help="also write the tables as Markdown to this file")
    p.add_argument("--sizes", type=_sizes, help="static SAs of the synthetic warehouses (default "
                                                "100,1000,10000,100000; quick: 100,1000)")
    p.add_argument("--scenarios", type=_list,
                   help="paper scenarios to run: names of bundled scenarios or their prefixes (exp1,exp4) or "
                        "YAML paths (default: every bundled exp*.yaml)")
    p.add_argument("--max-ticks", type=_positive, help="at most this many ticks per scenario and MPC scene")
    p.add_argument("--sections", type=_list, help="sections to run, of ticks,scaling,mpc,sparql (default: all)")
    p.add_argument("--seed", type=int, default=1, help="seed of the synthetic warehouses (default 1)")
    p.add_argument("--no-progress", action="store_true", help="no progress lines on stderr")


def resolve_scenarios(names: list[str] | None) -> list[Path] | None:
    """Bundled scenario files for names or prefixes of their stems (``exp1``), or YAML paths."""
    if names is None:
        return None
    from kgcop.tools.bench import bundled_scenarios

    bundled = bundled_scenarios()
    out: list[Path] = []
    for name in names:
        p = Path(name)
        if p.suffix in (".yaml", ".yml") and p.exists():
            out.append(p)
            continue
        hits = [b for b in bundled if b.stem == name] or [b for b in bundled if b.stem.startswith(name)]
        if len(hits) != 1:
            known = ", ".join(b.stem for b in bundled)
            raise InvalidInput(f"{name!r} names {len(hits)} bundled scenarios", node="--scenarios",
                               fix=f"use one of {known}, a unique prefix of one, or a YAML path")
        out.append(hits[0])
    return out


def command_line(args: argparse.Namespace) -> str:
    """The ``kgcop bench`` command equivalent to ``args`` (recorded in the report)."""
    parts = ["kgcop", "bench"]
    if args.quick:
        parts.append("--quick")
    if args.sizes:
        parts += ["--sizes", ",".join(str(n) for n in args.sizes)]
    if args.scenarios:
        parts += ["--scenarios", ",".join(args.scenarios)]
    if args.max_ticks:
        parts += ["--max-ticks", str(args.max_ticks)]
    if args.sections:
        parts += ["--sections", ",".join(args.sections)]
    if args.seed != 1:
        parts += ["--seed", str(args.seed)]
    if args.out:
        parts += ["--out", str(args.out)]
    if args.markdown:
        parts += ["--markdown", str(args.markdown)]
    return shlex.join(parts)


def run(args: argparse.Namespace) -> int:
    """Run the benchmark; print the tables; write the report(s); return the exit code."""
    from kgcop.tools import bench

    try:
        cfg = bench.BenchConfig.create(quick=args.quick, sizes=args.sizes,
                                       scenarios=resolve_scenarios(args.scenarios), max_ticks=args.max_ticks,
                                       sections=args.sections, seed=args.seed)
    except ValueError as exc:
        raise InvalidInput(str(exc), fix="see kgcop bench --help") from None

    from kgcop.progress import write

    def log(msg: str) -> None:
        if not args.no_progress:
            write(msg)     # above the bars of run_bench (tqdm)

    report = bench.run_bench(cfg, log=log, command=command_line(args), progress=not args.no_progress)
    print(bench.render_text(report), end="")
    if args.out:
        bench.write_json(report, args.out)
        print(f"wrote {args.out}")
    if args.markdown:
        args.markdown.parent.mkdir(parents=True, exist_ok=True)
        args.markdown.write_text(bench.render_markdown(report), encoding="utf-8")
        print(f"wrote {args.markdown}")
    return EXIT_OK if report["ok"] else EXIT_INVALID
