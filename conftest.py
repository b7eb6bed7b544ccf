"""Repository-wide pytest setup.

``skelarm.testing`` gives every test an empty default plugin registry (nothing is
loaded from installed entry points implicitly) and the ``skelarm_registry`` /
``skelarm_cli`` fixtures; ``pytester`` lets tests run pytest on generated test files.

Hypothesis runs without its wall-clock checks (no deadline, no "generation is slow"
health check): tests carry no wall-clock bounds, and on a busy shared machine those
checks fail tests that are correct.
"""

import os

from hypothesis import HealthCheck, settings

pytest_plugins = ["skelarm.testing", "pytester"]

settings.register_profile("skelarm", deadline=None, suppress_health_check=[HealthCheck.too_slow])
# CI runs the same examples every time (a red CI names a real, reproducible case);
# developers keep exploring new ones.
settings.register_profile("skelarm-ci", parent=settings.get_profile("skelarm"), derandomize=True)
settings.load_profile("skelarm-ci" if os.environ.get("CI") else "skelarm")
