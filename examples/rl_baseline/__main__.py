"""``python examples/rl_baseline [--steps N] ...``: PPO (stable-baselines3) vs
the active-inference agent vs a random policy on ``aifnav/SquaresNav-v0``.

Needs ``pip install ./python_bindings[rl]`` (stable-baselines3, torch, tqdm,
rich, matplotlib); see python_bindings/README.md, section "RL baseline".
"""

import sys
from pathlib import Path

# Run as a directory: make `rl_baseline` importable as a package.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from rl_baseline.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
