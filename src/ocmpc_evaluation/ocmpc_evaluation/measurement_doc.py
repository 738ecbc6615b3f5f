"""Measured numbers go into docs/ by the command that measures them, never by hand.

A `MeasurementLog` prints each result line as the command runs and, with `--doc FILE`, rewrites
its own section of FILE (between `<!-- name -->` and `<!-- /name -->`) with those lines, the exact
command, the machine and the date; the other sections of the page are left as they are.
"""
from __future__ import annotations

import datetime
import re
import shlex
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

from ocmpc_core.machine_info import machine

_SECTION = re.compile(r"<!-- ([\w.-]+) -->\n.*?<!-- /\1 -->", re.S)


def section_blocks(text: str) -> list[str]:
    """Every `<!-- name --> ... <!-- /name -->` block of a page, in order: what commands wrote
    into it, which a command that rewrites the whole page keeps."""
    return [m.group(0) for m in _SECTION.finditer(text)]


def write_section(path: Path | str, name: str, body: str) -> None:
    """Replace (or append) the section `name` of the markdown file `path`."""
    path = Path(path)
    text = path.read_text() if path.exists() else ""
    block = f"<!-- {name} -->\n{body.rstrip()}\n<!-- /{name} -->"
    pattern = re.compile(rf"<!-- {re.escape(name)} -->.*?<!-- /{re.escape(name)} -->", re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _: block, text)
    else:
        text = text.rstrip() + "\n\n" + block + "\n"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text if text.endswith("\n") else text + "\n")


class MeasurementLog:
    """`name` is the command's executable (and the section's name unless `section` is given)."""

    def __init__(self, name: str, title: str, argv: list[str] | None,
                 section: str | None = None) -> None:
        self.name, self.title, self.lines = name, title, []
        self.section = section or name
        args = sys.argv[1:] if argv is None else argv
        self.command = shlex.join(["ros2", "run", "ocmpc_evaluation", name, *args])

    def print(self, line: str) -> None:
        print(line, flush=True)
        self.lines.append(line)

    def write(self, path: Path | str | None) -> None:
        if path is None:
            return
        stamp = datetime.date.today().isoformat()
        body = (f"### {self.title}\n\n`{self.command}` — {machine()}, {stamp}:\n\n```\n"
                + "\n".join(self.lines) + "\n```\n")
        write_section(path, self.section, body)
        print(f"wrote section '{self.section}' of {path}")


def interleaved_medians_ms(variants: dict[str, Callable[[], object]], repeats: int,
                           warmup: int = 5) -> dict[str, float]:
    """Median ms of each variant's call, the variants called in turn `warmup + repeats` times
    (the first `warmup` rounds not counted), so the machine's load hits them alike."""
    times: dict[str, list[float]] = {name: [] for name in variants}
    for r in range(warmup + repeats):
        for name, call in variants.items():
            t0 = time.perf_counter()
            call()
            if r >= warmup:
                times[name].append(1000 * (time.perf_counter() - t0))
    return {name: statistics.median(t) for name, t in times.items()}
