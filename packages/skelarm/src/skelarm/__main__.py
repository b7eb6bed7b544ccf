"""``python -m skelarm``: the ``skelarm`` command."""

import sys

from skelarm.console import main

sys.exit(main())
