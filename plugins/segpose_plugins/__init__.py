"""The built-in plugins of segpose.

Each module registers its classes through the ``segpose`` entry-point group,
exactly as a third-party package would (see ``pyproject.toml``); the core
never imports this package.
"""
