"""``python -m mmbc_casadi ...`` is the ``mmbc`` command."""

import sys

from mmbc_casadi.cli import main

sys.exit(main())
