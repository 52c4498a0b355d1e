"""``kgcop simulate SCENARIO --out DIR [--animate] [--priority A,B,C,D] [--solver ipopt|sqpmethod]``.

Runs the scenario in closed loop and writes ``trajectory.csv``, ``summary.json``, ``trajectory.png`` (and
``animation.gif``) to DIR. ``--mcap run.mcap`` also logs the run for Foxglove (the behavior map as a
scene, the robot, the scan, people, commands, the COP per tick, fallbacks and standstills);
``--live`` serves the same stream to Foxglove over its WebSocket protocol on 127.0.0.1:8765 (``--host``,
``--port``), paced to real time (``--live-rate``). ``--explain`` also writes ``explain.jsonl``: per tick, the
command and the chain behind it (relevant BAs, every term's fate in Algorithm 3, binding constraints; see
``kgcop explain``); for a fleet one file per robot. Exit 0 when the run finished and the scenario's ``expect`` block holds, 1 when
an expectation failed, 2 when the scenario or its files could not be read.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from kgcop.errors import EXIT_INVALID, EXIT_OK, KgcopError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", type=Path, help="scenario YAML file")
    p.add_argument("--out", type=Path, required=True, help="output folder (created if missing)")
    p.add_argument("--animate", action="store_true", help="also write animation.gif")
    p.add_argument("--priority", help="override the scenario's priority, e.g. NoDamage,CompleteTask,Safety,Progress")
    p.add_argument("--solver", choices=("ipopt", "sqpmethod"), default="ipopt", help="MPC solver (default ipopt)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar even on a terminal")
    p.add_argument("--explain", action="store_true",
                   help="also write explain.jsonl: per tick, why this command (see kgcop explain)")
    p.add_argument("--processes", action="store_true",
                   help="fleet scenarios (robots:): run every robot's control loop in a process of its own")
    p.add_argument("--db", metavar="URL", help="read the map from this PostGIS database (shared with other robots) "
                                               "instead of the scenario's map file")
    p.add_argument("--robot-id", metavar="ID", help="with --db: this robot's name in the fleet (default: the "
                                                    "scenario's store.robot_id, else 'robot')")
    # Foxglove (issue 17): kgcop.sim.foxglove
    fx = p.add_argument_group("Foxglove")
    fx.add_argument("--mcap", type=Path, metavar="RUN.mcap", help="also write the run as an MCAP log for Foxglove")
    fx.add_argument("--live", action="store_true", help="serve the run live to Foxglove (WebSocket)")
    fx.add_argument("--host", default="127.0.0.1", help="address the live server binds to (default 127.0.0.1)")
    fx.add_argument("--port", type=int, default=8765, help="port of the live server (default 8765; 0: any free one)")
    fx.add_argument("--live-rate", type=float, default=1.0, metavar="X",
                    help="live: simulated seconds per wall-clock second (default 1; 0: as fast as it computes)")
    fx.add_argument("--live-hold", type=float, default=0.0, metavar="S",
                    help="live: keep serving the final scene for S seconds after the run (default 0)")


def run(args: argparse.Namespace) -> int:
    from kgcop.cli._args import check_output_dir
    from kgcop.errors import printable
    from kgcop.sim.runner import run_scenario, write_outputs
    from kgcop.sim.scenario import load_scenario

    check_output_dir(args.out, "--out")     # before the run, not after it
    scn = load_scenario(args.scenario)
    if args.db or args.robot_id:   # --- PostGIS store hook (issue 16) ---
        import dataclasses

        from kgcop.sim.scenario import StoreSpec
        if not args.db and scn.store is None:
            raise KgcopError("--robot-id needs a database (--db URL or the scenario's store:)", node="--robot-id")
        base = scn.store or StoreSpec(url=args.db)
        scn = dataclasses.replace(scn, store=dataclasses.replace(
            base, url=args.db or base.url, robot_id=args.robot_id or base.robot_id))
    if len(scn.members) > 1:
        return _run_fleet(args, scn)
    writer = _explain_writers(args, scn, [None]) if args.explain else None   # --explain (issue 15)
    try:
        recorder = _recorder(args, scn)
    except BaseException:
        if writer is not None:
            writer[None].close()
        raise
    observers = [o for o in (None if recorder is None else recorder.observer,
                             None if writer is None else writer[None]) if o is not None]
    try:
        result = run_scenario(scn, priority=args.priority, progress=None if not args.no_progress else False,
                              frame_every=2 if args.animate else 0, solver=args.solver,
                              observer=_chain(observers))
        if recorder is not None:
            recorder.finish(result)
            if recorder.server is not None and args.live_hold > 0:
                print(f"  serving the final scene on ws://{args.host}:{recorder.port} for {args.live_hold:g} s "
                      "(Ctrl-C to stop)")
                recorder.hold(args.live_hold)
    except KgcopError as exc:   # raised on the merged graph: name the file that holds the node
        raise exc.locate([*([str(scn.map)] if scn.map else []), *(str(b) for b in scn.behaviors)]) from None
    finally:
        if recorder is not None:
            recorder.close()
        if writer is not None:
            writer[None].close()
    try:
        written = write_outputs(result, args.out, animate=args.animate,
                                progress=args.animate and not args.no_progress and sys.stderr.isatty())
        if writer is not None:
            written.append(writer[None].path)
    except OSError as exc:
        raise KgcopError(f"cannot write the outputs: {exc.strerror or exc}", file=str(exc.filename or args.out),
                         fix="choose a writable --out folder") from None
    s = result.summary
    reached = ", ".join(f"{g['id']} at {g['t']:.1f} s" for g in s["goals_reached"]) or "none"
    print(printable(f"{scn.name}: goals reached {reached}; collisions {s['collisions']['ticks']}; "
                    f"no-enter entries {s['no_enter']['entries']}; fallbacks {s['solver']['fallbacks']}; "
                    f"tick median {s['tick_time_ms']['median']:.1f} ms, p95 {s['tick_time_ms']['p95']:.1f} ms"
                    + _standing(s)))
    for f in written:
        print(printable(f"  wrote {f}"))
    if args.mcap:
        print(printable(f"  wrote {args.mcap} ({recorder.messages} messages; open it in Foxglove)"))
    for failure in result.failures:
        print(printable(f"  EXPECTATION FAILED: {failure}"))
    return EXIT_OK if result.ok else EXIT_INVALID


def _standing(summary: dict) -> str:
    """The one-line summary's tail: why the robot stood still last, when it did not reach every goal."""
    stands = summary.get("standstills") or []
    if summary.get("all_goals_reached") or not stands:
        return ""
    last = stands[-1]
    return f"; stood still from {last['start']:.1f} s for {last['duration']:.1f} s: {last['reason']}"


def _run_fleet(args: argparse.Namespace, scn: object) -> int:
    """A fleet scenario: every robot's outputs in ``DIR/<robot id>/``, the fleet's in ``DIR/fleet_summary.json``."""
    import json

    from kgcop.errors import printable
    from kgcop.sim.runner import run_fleet, write_outputs

    if args.mcap or args.live or args.db:
        raise KgcopError("--mcap, --live and --db take one robot; this scenario is a fleet (robots:)",
                         node="--mcap" if args.mcap else "--live" if args.live else "--db",
                         fix="leave the option out, or run a one-robot scenario")
    if args.explain and args.processes:
        raise KgcopError("--explain reads each robot's controller, which --processes runs in another process",
                         node="--explain", fix="leave --processes out to explain a fleet run")
    writers = _explain_writers(args, scn, [m.id for m in scn.members]) if args.explain else {}  # type: ignore[attr-defined]

    def explain(steps: dict) -> None:
        for rid, step in steps.items():
            writers[rid](step)

    try:
        fleet = run_fleet(scn, priority=args.priority, progress=None if not args.no_progress else False,  # type: ignore[arg-type]
                          solver=args.solver, processes=args.processes, frame_every=2 if args.animate else 0,
                          observer=explain if writers else None)
    except KgcopError as exc:
        raise exc.locate([str(scn.map), *(str(b) for b in scn.behaviors)]) from None  # type: ignore[attr-defined]
    finally:
        for w in writers.values():
            w.close()
    try:
        written = []
        for rid, res in fleet.runs.items():
            written += write_outputs(res, args.out / rid, animate=args.animate)
            if rid in writers:
                written.append(writers[rid].path)
        p = args.out / "fleet_summary.json"
        p.write_text(json.dumps(fleet.summary, indent=2, default=str) + "\n")
        written.append(p)
    except OSError as exc:
        raise KgcopError(f"cannot write the outputs: {exc.strerror or exc}", file=str(exc.filename or args.out),
                         fix="choose a writable --out folder") from None
    s = fleet.summary
    for rid, res in fleet.runs.items():
        rs = res.summary
        reached = ", ".join(f"{g['id']} at {g['t']:.1f} s" for g in rs["goals_reached"]) or "none"
        print(printable(f"{scn.name} / {rid}: goals reached {reached}; collisions {rs['collisions']['ticks']}; "  # type: ignore[attr-defined]
                        f"no-enter entries {rs['no_enter']['entries']}; fallbacks {rs['solver']['fallbacks']}"
                        + _standing(rs)))
    print(printable(f"robot-robot contacts: {s['robot_contacts']['ticks']} tick(s)"))
    for f in written:
        print(printable(f"  wrote {f}"))
    for failure in fleet.failures:
        print(printable(f"  EXPECTATION FAILED: {failure}"))
    return EXIT_OK if fleet.ok else EXIT_INVALID


def _recorder(args: argparse.Namespace, scn: object) -> object:
    """The Foxglove recorder of ``--mcap`` / ``--live``, or None."""
    if not args.mcap and not args.live:
        return None
    from kgcop.errors import InvalidInput
    if not 0 <= args.port <= 65535:
        raise InvalidInput(f"port {args.port} is not 0..65535", node="--port")
    from kgcop.sim.foxglove import FoxgloveRecorder
    rec = FoxgloveRecorder(scn, mcap=args.mcap, live=args.live, host=args.host, port=args.port, rate=args.live_rate)
    if rec.server is not None:
        print(f"  live: Foxglove can connect to ws://{args.host}:{rec.port} (Open connection > Foxglove WebSocket)")
        if args.host not in ("127.0.0.1", "localhost", "::1"):
            import sys
            print(f"kgcop simulate: warning: the live server listens on {args.host}, not only on this machine; "
                  "anyone who can reach it sees the run", file=sys.stderr)
    return rec


def _explain_writers(args: argparse.Namespace, scn: object, ids: list) -> dict:
    """``--explain``: an :class:`~kgcop.analysis.explain.ExplainWriter` per robot id (None: the one robot of
    a single-robot run, writing ``DIR/explain.jsonl``; a fleet's robots write ``DIR/<id>/explain.jsonl``)."""
    from kgcop.analysis.explain import ExplainWriter
    from kgcop.assembly import compile_sources
    from kgcop.knowledge.rdf_out import sb_labels

    behaviors = [str(b) for b in scn.behaviors]  # type: ignore[attr-defined]
    # the SBs' labels; the map (absent for a scenario on a PostGIS store) adds nothing to them
    files = [str(scn.map), *behaviors] if scn.map is not None else behaviors  # type: ignore[attr-defined]
    try:
        labels = sb_labels(compile_sources(files))
    except KgcopError as exc:
        raise exc.locate(files) from None
    writers = {}
    try:
        for rid in ids:
            writers[rid] = ExplainWriter(args.out / "explain.jsonl" if rid is None else args.out / rid / "explain.jsonl",
                                         labels=labels)
    except OSError as exc:
        for w in writers.values():
            w.close()
        raise KgcopError(f"cannot write the output: {exc.strerror or exc}", file=str(exc.filename or args.out),
                         fix="choose a writable --out folder") from None
    return writers


def _chain(observers: list[Callable[[Any], str | None]]) -> Callable[[Any], str | None] | None:
    """One ``observer`` for :func:`kgcop.sim.runner.run_scenario` that calls ``observers`` in turn; the first
    that ends the run (returns a reason) wins. None when there are none."""
    if not observers:
        return None
    if len(observers) == 1:
        return observers[0]

    def observe(step: Any) -> str | None:
        ended = None
        for o in observers:
            reason = o(step)
            ended = ended if ended is not None else reason
        return ended
    return observe
