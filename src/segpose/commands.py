"""Subcommands beyond ``plugins``: filled in as the runner and reports land."""

from __future__ import annotations

import click


def register(group: click.Group) -> None:
    """Attach the optional subcommands to the ``segpose`` group."""
