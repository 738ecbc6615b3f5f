"""A benchmark run's episodes as they finish, one JSON line each, so that a long run (the Flow
baselines: ~10 s a plan on this CPU) can be stopped and resumed — by a later session, another
machine, or after a kill — without losing or repeating an episode.

The first line holds the settings that decide the results (`BenchmarkConfig` less how the work is
spread: device, threads, compilation); resuming under other settings is refused, naming them.
Every later line is an episode record or a scenario that could not be laid out. A last line cut
off by a kill is dropped with a warning: that episode runs again.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import numpy as np

from .episode_metrics import EpisodeRecord

# how the work is spread, not what it measures: may differ between the parts of one log
NOT_RESULT_SETTINGS = ("device", "torch_threads", "compile")

# settings added after logs were written, with the value every earlier run had
IMPLIED_SETTINGS = {"samples": 200, "chain_fraction": 0.0, "keep_out_margin_m": 0.0,
                    "horizon": 5, "tool_weight": 0.0, "shorten_strokes": False}

Key = tuple[str, str, int]  # scenario, method, seed


def result_settings(config: dict) -> dict:
    return {k: v for k, v in config.items() if k not in NOT_RESULT_SETTINGS}


def record_from_json(d: dict) -> EpisodeRecord:
    return EpisodeRecord(d["scenario"], d["method"], int(d["seed"]),
                         np.asarray(d["distances_m"], dtype=np.float64), list(d["plan_ms"]),
                         int(d["refused_pushes"]), int(d["arm_link_contacts"]),
                         float(d["robot_s"]), list(d.get("max_displacement_m", [])),
                         tuple(d.get("goal_objects", ())))


class EpisodeLog:
    """Append-only JSON-lines file of a benchmark run's finished episodes."""

    def __init__(self, path: str | Path, settings: dict) -> None:
        self.path, self.settings = Path(path), result_settings(settings)
        self.records: dict[Key, EpisodeRecord] = {}
        self.skipped: dict[Key, str] = {}
        if self.path.exists() and self.path.stat().st_size > 0:
            self._read()
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._write({"settings": self.settings})

    def _read(self) -> None:
        lines = self.path.read_text().splitlines()
        try:
            header = json.loads(lines[0])["settings"]
        except (json.JSONDecodeError, KeyError, TypeError) as e:
            raise ValueError(f"{self.path}: first line is not an episode log header ({e})") from e
        header = {k: tuple(v) if isinstance(v, list) else v for k, v in header.items()}
        header = {**{k: v for k, v in IMPLIED_SETTINGS.items() if k in self.settings}, **header}
        mine = {k: tuple(v) if isinstance(v, list) else v for k, v in self.settings.items()}
        differ = sorted(k for k in header.keys() | mine.keys() if header.get(k) != mine.get(k))
        if differ:
            raise ValueError(
                f"{self.path} was written with other settings: "
                + ", ".join(f"{k} {header.get(k)!r} there, {mine.get(k)!r} now" for k in differ)
                + "; resume with the same settings or start a new log")
        for i, line in enumerate(lines[1:], start=2):
            try:
                d = json.loads(line)
            except json.JSONDecodeError:
                if i == len(lines):
                    print(f"{self.path}: last line {i} was cut off (a killed run); that episode "
                          "runs again", file=sys.stderr)
                    self._drop_last_line()
                    break
                raise ValueError(f"{self.path}: line {i} is not JSON") from None
            key = (d["scenario"], d["method"], int(d["seed"]))
            if "skipped" in d:
                self.skipped[key] = d["skipped"]
            else:
                self.records[key] = record_from_json(d)

    def _drop_last_line(self) -> None:
        text = self.path.read_text()
        self.path.write_text(text[: text.rstrip("\n").rfind("\n") + 1])

    def _write(self, entry: dict) -> None:
        with self.path.open("a") as f:
            f.write(json.dumps(entry) + "\n")
            f.flush()
            os.fsync(f.fileno())

    def __contains__(self, key: Key) -> bool:
        return key in self.records or key in self.skipped

    def add(self, record: EpisodeRecord) -> None:
        self.records[(record.scenario, record.method, record.seed)] = record
        self._write(record.to_json())

    def skip(self, key: Key, why: str) -> None:
        self.skipped[key] = why
        self._write({"scenario": key[0], "method": key[1], "seed": key[2], "skipped": why})
