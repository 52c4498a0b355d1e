"""Progress bars on stderr through tqdm (the one place that knows the library), for long commands.

``with bar(total, desc="exp1", unit="tick", enabled=show) as b: ... b.update(1, t=3.2)`` shows a tqdm bar
when ``enabled`` and does nothing otherwise (so callers need no branches). :func:`write` prints a line
without breaking a bar that is on screen. tqdm throttles its redraws (``mininterval``), so an update
costs well under a microsecond of the caller's time (``benchmarks/bench_progress.py``).
"""
from __future__ import annotations

import sys
import time
from typing import Any, Self


class _Bar:
    def __init__(self, total: int | None, desc: str, unit: str, enabled: bool, **kw: Any) -> None:
        self._bar = None
        self._postfix_at = -1.0
        if enabled:
            from tqdm import tqdm
            self._bar = tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True,
                             mininterval=0.2, leave=True, **kw)

    def update(self, n: int = 1, **postfix: Any) -> None:
        """Advance by ``n``; ``postfix`` (e.g. ``t=3.2``) is shown after the bar (formatted only as often
        as the bar redraws)."""
        if self._bar is not None:
            now = time.monotonic()
            if postfix and now - self._postfix_at >= 0.2:
                self._postfix_at = now
                self._bar.set_postfix(postfix, refresh=False)
            self._bar.update(n)

    def set_description(self, text: str) -> None:
        if self._bar is not None:
            self._bar.set_postfix_str(text, refresh=False)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def bar(total: int | None, *, desc: str = "", unit: str = "it", enabled: bool = True, **kw: Any) -> _Bar:
    """A progress bar of ``total`` steps on stderr (nothing when not ``enabled``)."""
    return _Bar(total, desc, unit, enabled, **kw)


def write(message: str) -> None:
    """Print ``message`` on stderr above any bar on screen."""
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        print(message, file=sys.stderr, flush=True)
        return
    tqdm.write(message, file=sys.stderr)


__all__ = ["bar", "write"]
