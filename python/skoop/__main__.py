"""``python -m skoop``, the form torchrun starts: ``torchrun --nproc_per_node 2 -m skoop train ...``."""

import sys

from skoop.cli import main

sys.exit(main())
