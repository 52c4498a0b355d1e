"""The ``kgcop`` command line. Each subcommand lives in its own module ``kgcop.cli.<name>`` exposing
``add_arguments(parser)`` and ``run(args) -> int``; modules are imported only when their command runs.

Errors derived from :class:`kgcop.errors.KgcopError` are printed as one readable message (never a
traceback) and turned into their exit code. Any other exception is a bug: it is shown in full and the
command exits with 3.
"""
from __future__ import annotations

import argparse
import importlib
import sys

from kgcop import __version__
from kgcop.errors import KgcopError

#: subcommand name -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "validate": ("kgcop.cli.validate", "check semantic behaviors, maps and priorities against the SHACL shapes"),
    "behavior-map": ("kgcop.cli.behavior_map", "build the behavior map of a semantic map and SBs (GeoJSON, PNG)"),
    "cop": ("kgcop.cli.cop", "print the constraint-based optimisation problem for one robot pose"),
    "simulate": ("kgcop.cli.simulate", "run a scenario in closed loop with the simulator"),
    "demo": ("kgcop.cli.demo", "run the paper's experiments on the bundled data"),
    "bench": ("kgcop.cli.bench", "benchmark the control loop and its stages"),
    "campaign": ("kgcop.cli.campaign", "randomized closed-loop safety campaign"),
    "analyze": ("kgcop.cli.analyze", "where does this composition of behaviors work? (sampled poses, deadlocks)"),
    "explain": ("kgcop.cli.explain", "why this command? the chain from behavior areas through Algorithm 3"),
    # ecosystem (issue 17): formats of other tools
    "export": ("kgcop.cli.export", "export the behavior map as Nav2 costmap-filter masks or a VDA 5050 zone set"),
    "import": ("kgcop.cli.import_", "import a map from another tool (Lanelet2 OSM) as a GeoJSON semantic map"),
    "map": ("kgcop.cli.map", "the shared semantic map in PostGIS: push a map, inject behavior areas"),
}


def plain_text(doc: str) -> str:
    """A module docstring as help text: reST roles and literals (``x``, :func:`x`) shown as plain text."""
    import re
    doc = re.sub(r":[a-z]+:`~?([^`]+)`", lambda m: m.group(1).rsplit(".", 1)[-1] if "~" in m.group(0)
                 else m.group(1), doc)
    return doc.replace("``", "")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="kgcop", description="Program how a mobile robot moves by annotating a map.")
    parser.add_argument("--version", action="version", version=f"kgcop {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in COMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
    return parser


def _tolerant_output() -> None:
    """Characters the terminal cannot encode are written as escapes rather than raising (messages are
    :func:`kgcop.errors.printable` already; this also covers a terminal that is not UTF-8)."""
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        if reconfigure is not None:
            try:
                reconfigure(errors="backslashreplace")
            except (ValueError, OSError):  # a closed or unusual stream: leave it
                pass


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    _tolerant_output()
    if not argv or argv[0] not in COMMANDS:
        # no command yet: the top-level parser answers --help / --version and reports unknown commands
        build_parser().parse_args(argv)
        build_parser().print_help()
        return 2
    command = argv[0]
    module_name, help_text = COMMANDS[command]
    module = importlib.import_module(module_name)
    sub = argparse.ArgumentParser(prog=f"kgcop {command}", description=plain_text(module.__doc__ or help_text),
                                  formatter_class=argparse.RawDescriptionHelpFormatter)
    module.add_arguments(sub)
    args = sub.parse_args(argv[1:])
    try:
        return int(module.run(args) or 0)
    except KgcopError as exc:
        if getattr(args, "format", None) == "json":   # a machine reads the output: the error in JSON too
            import json
            print(json.dumps({"command": command, "exit_code": exc.exit_code,
                              "error": exc.problem.to_dict()}, indent=2))
        print(f"kgcop {command}: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"kgcop {command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
