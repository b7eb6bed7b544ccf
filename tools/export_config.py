"""Write the scenario embedded in a run log as an editable TOML file.

    uv run python tools/export_config.py run.sklog.npz --output edited.toml

Loading the result and running it reproduces the run. A thin wrapper over
`skelarm.seedcli.export_config_main`.
"""

import sys

from skelarm.seedcli import export_config_main

if __name__ == "__main__":
    sys.exit(export_config_main())
