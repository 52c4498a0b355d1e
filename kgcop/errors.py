"""Errors that reach users. Every one names the place (file, node) and says how to fix it.

Exit codes used by the CLI:
  0  success / conforms
  1  input read fine but does not conform (validation report, scenario outcome failed)
  2  input could not be read or parsed, or was refused (unsafe, too large, unknown format)
"""
from __future__ import annotations

from dataclasses import dataclass

EXIT_OK = 0
EXIT_INVALID = 1
EXIT_UNREADABLE = 2


@dataclass
class Problem:
    """One finding in a report: where, what, and how to fix it."""

    file: str | None
    node: str | None
    message: str
    fix: str = ""
    line: int | None = None
    column: int | None = None
    severity: str = "error"
    source: str = ""  # which check produced it (a SHACL shape IRI or a Python check name)

    def where(self) -> str:
        if self.file is None and self.node and self.node.startswith("--"):
            return f"option {self.node}"      # a command-line option, not a node of a file
        parts = [self.file or "<input>"]
        if self.line is not None:
            parts.append(f"line {self.line}" + (f", column {self.column}" if self.column is not None else ""))
        if self.node:
            parts.append(f"node {self.node}")
        return ", ".join(parts)

    def to_dict(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if v not in (None, "")}

    def __str__(self) -> str:
        text = f"{self.where()}: {self.message}"
        if self.fix:
            text += f"\n    fix: {self.fix}"
        return text


class KgcopError(Exception):
    """Base class of errors with a user-facing message. ``exit_code`` is what the CLI returns."""

    exit_code = EXIT_INVALID

    def __init__(self, message: str, *, file: str | None = None, node: str | None = None, fix: str = "",
                 line: int | None = None, column: int | None = None):
        self.problem = Problem(file=file, node=node, message=message, fix=fix, line=line, column=column)
        super().__init__(str(self.problem))

    def at(self, file: str | None, node: str | None = None) -> KgcopError:
        """Name ``file`` (and ``node``, e.g. a YAML path, replacing the one given) as the place of an error
        raised by code that did not know it; returns ``self``."""
        pr = self.problem
        if file is not None and pr.file is None:
            pr.file = str(file)
        if node is not None:
            pr.node = node
        self.args = (str(pr),)
        return self

    def locate(self, paths: list[str] | tuple[str, ...]) -> KgcopError:
        """Fill in the file (and line) of an error raised on a merged graph, which knows only the node:
        the first of ``paths`` whose text names the node (as ``:ID``, ``/ID``, ``#ID`` or ``"ID"``).
        Best effort; returns ``self``."""
        pr = self.problem
        if pr.file is not None or not pr.node:
            return self
        import re
        from pathlib import Path

        local = pr.node.rsplit("#", 1)[-1].rsplit("/", 1)[-1]
        name = r'[:/#"]' + re.escape(local) + r'(?![\w-])'
        # where the node is described (a Turtle subject, a JSON-LD "@id"), else where it is named
        patterns = (re.compile(r'(?m)^\s*(?:\S*' + name + r'|"@id"\s*:\s*"[^"]*' + name + ')'), re.compile(name))
        for path in paths:
            try:
                p = Path(path)
                if p.stat().st_size > 64 * 2**20:
                    continue
                text = p.read_text(encoding="utf-8", errors="replace")
            except OSError:
                continue
            m = patterns[0].search(text) or patterns[1].search(text)
            if m:
                start = m.start() + len(m.group(0)) - len(m.group(0).lstrip())
                pr.file, pr.line = str(path), text.count("\n", 0, start) + 1
                self.args = (str(pr),)
                return self
        return self


class UnreadableInput(KgcopError):
    """A file could not be read or parsed (syntax error, unknown format, too large)."""

    exit_code = EXIT_UNREADABLE


class UnsafeInput(KgcopError):
    """A file asked for something kgcop refuses to do while loading (network, other files, entity expansion)."""

    exit_code = EXIT_UNREADABLE


class UsageError(KgcopError):
    """A command line that cannot be carried out as given (an unknown key for an option, ...): exit 2 like
    argparse's own usage errors."""

    exit_code = EXIT_UNREADABLE


class InvalidInput(KgcopError):
    """A file was read but its content is wrong (e.g. unknown EB, bad parameters)."""

    exit_code = EXIT_INVALID
