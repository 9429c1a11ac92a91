"""``python -m skilllib.cli``: the ``skilllib`` command line."""

import sys

from skilllib.cli import main

sys.exit(main())
