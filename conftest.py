"""Repository-wide pytest setup.

``skelarm.testing`` gives every test an empty default plugin registry (nothing is
loaded from installed entry points implicitly) and the ``skelarm_registry`` /
``skelarm_cli`` fixtures; ``pytester`` lets tests run pytest on generated test files.
"""

pytest_plugins = ["skelarm.testing", "pytester"]
