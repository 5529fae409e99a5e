"""`python -m workbench.cli`: the same entry point as the `smpc2rl` script."""

import sys

from workbench.cli.main import main

sys.exit(main())
