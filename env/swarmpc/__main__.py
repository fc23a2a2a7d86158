"""`python -m swarmpc ...` is the `swarmpc` console script."""

from .cli import main

raise SystemExit(main())
