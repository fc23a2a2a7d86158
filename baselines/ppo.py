"""The PPO baseline: Stable-Baselines3 PPO with parameter sharing on the batched env.

    python -m baselines.ppo train --config paper_unicycle --steps 300000 --seed 0 --out DIR
    python -m baselines.ppo evaluate --checkpoint DIR --episodes 20 --seed 0

`load_policy(path)` returns the checkpoint as a policy of the swarmpc protocol
(`swarmpc.policies.learned.SB3Policy`). Training, evaluation and the checkpoint format are in
`baselines.sb3_common`; needs the `rl` extra.
"""

from __future__ import annotations

import sys
from pathlib import Path

from swarmpc.policies.learned import SB3Policy
from swarmpc.policies.learned import load_policy as _load

from .sb3_common import main


def load_policy(path: str | Path) -> SB3Policy:
    """The PPO checkpoint folder `path` (or its model.zip) as a policy."""
    return _load(path, algo="ppo")


if __name__ == "__main__":
    sys.exit(main("ppo"))
