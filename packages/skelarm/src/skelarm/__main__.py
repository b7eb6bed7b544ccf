"""``python -m skelarm``: the ``skelarm`` command."""

import sys

from skelarm.cli import main

sys.exit(main())
