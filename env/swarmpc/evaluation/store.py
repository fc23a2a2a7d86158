"""The results folder of a sweep, resumable.

``<out>/episodes.jsonl`` holds one record per finished episode, keyed by (scenario id,
policy spec, seed); a re-run reads it and runs only the missing episodes. A line cut
short (an interrupted write) is dropped when the file is opened, so appending never
glues a record onto a partial one. ``<out>/manifest.json`` names the suite and its
content hash: a folder holding results of a changed suite is refused (a ConfigError on
field ``out``) instead of mixing old and new results; ``overwrite=True`` starts afresh.
Example trajectories go to ``<out>/trajectories/<scenario>__<policy>__<seed>.json``.
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ..config import _config_error
from ..records import to_jsonable
from .suite import Suite

EPISODES = "episodes.jsonl"
MANIFEST = "manifest.json"
TRAJECTORIES = "trajectories"

Key = tuple[str, str, int]


def key_of(record: dict[str, Any]) -> Key:
    return (str(record["scenario"]), str(record["policy"]), int(record["seed"]))


def safe_name(text: str) -> str:
    """A file-name-safe form of a scenario id or policy spec."""
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "_"


class ResultStore:
    """The folder's records, and appending to them (one process writes)."""

    def __init__(self, out: str | os.PathLike[str], suite: Suite, overwrite: bool = False) -> None:
        self.out = Path(out)
        self.suite = suite
        self.out.mkdir(parents=True, exist_ok=True)
        self.path = self.out / EPISODES
        manifest = self.out / MANIFEST
        if overwrite:
            for p in (self.path, manifest):
                if p.exists():
                    p.unlink()
        if manifest.exists():
            try:
                old = json.loads(manifest.read_text(encoding="utf-8"))
            except (OSError, ValueError):
                old = {}
            if old.get("suite_hash") != suite.hash:
                msg = (
                    f"{self.out} holds results of suite {old.get('suite')!r} (hash {old.get('suite_hash')}), not of "
                    f"{suite.name!r} as given now (hash {suite.hash}); pass another --out or --overwrite"
                )
                raise _config_error(msg, [("out", msg)])
        else:
            manifest.write_text(
                json.dumps({"suite": suite.name, "suite_hash": suite.hash, "suite_document": suite.document}, indent=1)
                + "\n",
                encoding="utf-8",
            )
        self.records: dict[Key, dict[str, Any]] = {}
        self._load()

    def _load(self) -> None:
        if not self.path.exists():
            return
        good: list[str] = []
        dropped = 0
        with self.path.open("r", encoding="utf-8", errors="replace") as f:
            for line in f:
                try:
                    rec = json.loads(line)
                    key = key_of(rec)
                except (ValueError, KeyError, TypeError):
                    dropped += 1
                    continue
                if rec.get("suite_hash") != self.suite.hash:
                    dropped += 1
                    continue
                self.records[key] = rec
                good.append(json.dumps(rec, allow_nan=False))
        if dropped:
            # Rewrite without the partial lines (atomically), so appends start on a fresh line.
            tmp = self.path.with_suffix(".jsonl.tmp")
            tmp.write_text("".join(g + "\n" for g in good), encoding="utf-8")
            os.replace(tmp, self.path)
        self.dropped = dropped

    def done(self, key: Key) -> bool:
        return key in self.records

    def add(self, record: dict[str, Any]) -> None:
        """Append one record (its trajectory, if any, goes to its own file)."""
        trajectory = record.pop("trajectory", None)
        if trajectory is not None:
            self.write_trajectory(record, trajectory)
        line = json.dumps(to_jsonable(record), allow_nan=False)
        with self.path.open("a", encoding="utf-8") as f:
            f.write(line + "\n")
            f.flush()
        self.records[key_of(record)] = json.loads(line)

    def trajectory_path(self, scenario: str, policy: str, seed: int) -> Path:
        return self.out / TRAJECTORIES / f"{safe_name(scenario)}__{safe_name(policy)}__{seed}.json"

    def write_trajectory(self, record: dict[str, Any], trajectory: dict[str, Any]) -> Path:
        path = self.trajectory_path(record["scenario"], record["policy"], int(record["seed"]))
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(to_jsonable(trajectory)), encoding="utf-8")
        return path

    def select(self, policies: Iterable[str], seeds: Iterable[int]) -> list[dict[str, Any]]:
        """The records of this suite's scenarios for ``policies`` and ``seeds``, in
        (scenario, policy, seed) order of the suite and the arguments."""
        out = []
        for s in self.suite.scenarios:
            for p in policies:
                for k in seeds:
                    r = self.records.get((s.id, p, int(k)))
                    if r is not None:
                        out.append(r)
        return out


__all__ = ["EPISODES", "MANIFEST", "TRAJECTORIES", "ResultStore", "key_of", "safe_name"]
