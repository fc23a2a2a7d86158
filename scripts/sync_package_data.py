"""Copy the shipped configs into the package, or check that the copies are identical.

configs/ is the user-facing folder (README, CLI examples, the Rust tests read it);
env/swarmpc/data/ holds byte-identical copies that the wheel ships, so that scenario and
controller names resolve from any install (see DEVELOPERS.md, "Shipped configs in the
wheel"). After editing a file under configs/, run

    python scripts/sync_package_data.py          # copy configs/ -> env/swarmpc/data/
    python scripts/sync_package_data.py --check  # exit 1 listing every difference

tests/python/test_package_data.py runs the check.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "configs"
TARGET = ROOT / "env" / "swarmpc" / "data"
#: The configs/ subfolders that ship in the package.
MIRRORED = ("scenarios", "controllers", "suites")


def differences() -> list[str]:
    """One line per file that is missing, extra or different in the package copy."""
    out = []
    for sub in MIRRORED:
        src = {p.name: p for p in (SOURCE / sub).glob("*.json")}
        dst = {p.name: p for p in (TARGET / sub).glob("*.json")}
        for name in sorted(src.keys() - dst.keys()):
            out.append(f"missing in env/swarmpc/data/{sub}/: {name}")
        for name in sorted(dst.keys() - src.keys()):
            out.append(f"not in configs/{sub}/ (stale copy): env/swarmpc/data/{sub}/{name}")
        for name in sorted(src.keys() & dst.keys()):
            if src[name].read_bytes() != dst[name].read_bytes():
                out.append(f"differs from configs/{sub}/{name}: env/swarmpc/data/{sub}/{name}")
    return out


def sync() -> None:
    for sub in MIRRORED:
        target = TARGET / sub
        if target.exists():
            shutil.rmtree(target)
        target.mkdir(parents=True)
        for p in sorted((SOURCE / sub).glob("*.json")):
            shutil.copyfile(p, target / p.name)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only report differences (exit 1 if any)")
    args = parser.parse_args()
    if args.check:
        diffs = differences()
        for line in diffs:
            print(line)
        return 1 if diffs else 0
    sync()
    return 0


if __name__ == "__main__":
    sys.exit(main())
