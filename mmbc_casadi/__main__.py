"""``python -m mmbc_casadi ...`` is the ``mmbc`` command."""

import sys

from .cli import main

sys.exit(main())
