"""Errors that reach users. Every one names the place (file, node) and says how to fix it.

Exit codes used by the CLI:
  0  success / conforms
  1  input read fine but does not conform (validation report, scenario outcome failed)
  2  input could not be read or parsed, or was refused (unsafe, too large, unknown format)
"""
from __future__ import annotations

import re
from dataclasses import dataclass

EXIT_OK = 0
EXIT_INVALID = 1
EXIT_UNREADABLE = 2

#: longest run of characters without a space that messages show in full (values from files can be megabytes)
MAX_SHOWN_RUN = 300
#: control characters (C0 but newline, DEL, C1), bidirectional overrides and isolates, line and paragraph
#: separators, and lone surrogates: a value from a file must not clear the screen, retitle the terminal
#: (ESC/OSC sequences), reorder what is shown, or fail to encode
_UNSAFE = re.compile("[\x00-\x09\x0b-\x1f\x7f-\x9f\u200e\u200f\u202a-\u202e\u2028\u2029\u2066-\u2069"
                     "\ud800-\udfff]")


def printable(text: str, *, max_run: int = MAX_SHOWN_RUN) -> str:
    """``text`` safe to print on a terminal: unsafe characters (see ``_UNSAFE``) written as escapes
    (``\\x1b``, ``\\u202e``, ``\\ud800``), and every run of more than ``max_run`` characters without a space
    cut to its start and end with the number of characters left out."""
    text = _UNSAFE.sub(lambda m: m.group().encode("unicode_escape").decode("ascii"), text)
    if len(text) <= max_run:
        return text
    keep = max_run // 2

    def cut(m: re.Match[str]) -> str:
        run = m.group()
        return f"{run[:keep]}...[{len(run) - keep - 20} characters]...{run[-20:]}"
    return re.sub(rf"\S{{{max_run + 1},}}", cut, text)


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
            return f"option {printable(self.node)}"      # a command-line option, not a node of a file
        parts = [printable(self.file) if self.file else "<input>"]
        if self.line is not None:
            parts.append(f"line {self.line}" + (f", column {self.column}" if self.column is not None else ""))
        if self.node:
            parts.append(f"node {printable(self.node)}")
        return ", ".join(parts)

    def to_dict(self) -> dict:
        """The problem as JSON-ready data; texts are :func:`printable` as in the text report."""
        return {k: printable(v) if isinstance(v, str) else v for k, v in self.__dict__.items() if v not in (None, "")}

    def __str__(self) -> str:
        text = f"{self.where()}: {printable(self.message)}"
        if self.fix:
            text += f"\n    fix: {printable(self.fix)}"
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

        local = pr.node.strip("<>").rsplit("#", 1)[-1].rsplit("/", 1)[-1]
        name = r'[:/#"]' + re.escape(local) + r'(?![\w-])'
        # where the node is described (a Turtle subject, a JSON-LD "@id"), else where it is named
        patterns = (re.compile(r'(?m)^\s*(?:\S*' + name + r'|"@id"\s*:\s*"[^"]*' + name + ')'), re.compile(name))
        for path in paths:
            try:
                p = Path(path)
                if p.stat().st_size > 64 * 2**20:
                    continue
                text = p.read_text(encoding="utf-8", errors="replace").replace("\r\n", "\n").replace("\r", "\n")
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
