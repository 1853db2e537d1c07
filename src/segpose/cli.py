"""The ``segpose`` command line.

User mistakes (a bad file, an unknown plugin, an invalid experiment) print one
clear line and exit with status 2; they never show a traceback.
"""

from __future__ import annotations

import json
import sys
import warnings
from typing import Any

import click

from . import __version__
from .errors import SegposeError
from .registry import get_registry


class _Group(click.Group):
    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except SegposeError as exc:
            click.echo(f"segpose: error: {exc}", err=True)
            ctx.exit(2)


@click.group(cls=_Group)
@click.version_option(__version__, prog_name="segpose")
def main() -> None:
    """Compare bone-pose estimators and prefilters on skin-marker motion capture."""


@main.command("plugins")
@click.option("--json", "as_json", is_flag=True, help="Machine-readable output.")
@click.option("--kind", type=click.Choice(["prefilter", "estimator", "dataset"]), default=None)
def plugins_cmd(as_json: bool, kind: str | None) -> None:
    """List installed plugins: kind, name, version, origin and parameters."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # load failures are listed below, once
        reg = get_registry()
    rows = [i.describe() for i in reg.all() if kind is None or i.kind == kind]
    conflicts = [f"{k}/{n}" for (k, n) in reg.conflicts()]
    if as_json:
        click.echo(
            json.dumps(
                {"plugins": rows, "load_errors": reg.load_errors, "conflicts": conflicts}, indent=2
            )
        )
        return
    width = max((len(r["name"]) for r in rows), default=4)
    click.echo(f"{'KIND':<10} {'NAME':<{width}} {'VERSION':<9} ORIGIN")
    for r in rows:
        click.echo(f"{r['kind']:<10} {r['name']:<{width}} {r['version']:<9} {r['origin']}")
        if r["summary"]:
            click.echo(f"{'':<10} {'':<{width}} {r['summary']}")
        params = ", ".join(
            p["name"] + ("" if p["required"] else f"={p['default']!r}") for p in r["parameters"]
        )
        if params:
            click.echo(f"{'':<10} {'':<{width}} parameters: {params}")
        if r["notes"]:
            for line in str(r["notes"]).strip().splitlines():
                click.echo(f"{'':<10} {'':<{width}} {line.strip()}")
    for name, err in sorted(reg.load_errors.items()):
        click.echo(f"warning: plugin {name!r} failed to load: {err}", err=True)
    for c in conflicts:
        click.echo(f"warning: {c} is registered by more than one plugin", err=True)


def _register_subcommands() -> None:
    # Subcommands that live in their own modules (runner, report, demo).
    from . import commands

    commands.register(main)


_register_subcommands()


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
