"""``kgcop validate FILE... [--format text|json]``: check application files against the kgcop shapes.

Exit codes: 0 everything conforms (one OK line; warnings, if any, go to stderr), 1 a report of problems
(file, node, what is wrong, how to fix it), 2 a file could not be read, parsed (with line and column) or
was refused by the safe loader.
"""
from __future__ import annotations

import argparse
import json
import sys

from kgcop.cli import _args
from kgcop.errors import EXIT_INVALID, EXIT_OK, KgcopError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``kgcop validate``."""
    parser.add_argument("files", nargs="+", metavar="FILE",
                        help="semantic behaviors, semantic maps and priorities (.ttl, .jsonld, .json, .geojson), "
                             "validated together")
    parser.add_argument("--format", choices=("text", "json"), default="text",
                        help="report format (default: text)")
    _args.add_origin(parser)


def run(args: argparse.Namespace) -> int:
    """Validate ``args.files``; print the report; return the exit code."""
    from kgcop.knowledge.validate import validate

    try:
        report = validate(args.files, origin=getattr(args, "origin", None))
    except KgcopError as exc:
        if args.format != "json":
            raise  # the dispatcher prints the message and returns exc.exit_code
        print(json.dumps({"conforms": False, "files": list(args.files), "unreadable": True,
                          "problems": [exc.problem.to_dict()]}, indent=2))
        return exc.exit_code
    if args.format == "json":
        print(report.to_json())
    elif report.conforms:
        print(report.summary())
        for p in report.warnings:
            print(f"[{p.severity}] {p}", file=sys.stderr)
    else:
        print(report.to_text())
    return EXIT_OK if report.conforms else EXIT_INVALID
