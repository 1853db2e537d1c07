"""The command line: version, plugin listing, clean errors."""

from __future__ import annotations

import json
import subprocess
import sys

from click.testing import CliRunner

import segpose
from segpose.cli import main


def test_version() -> None:
    r = CliRunner().invoke(main, ["--version"])
    assert r.exit_code == 0 and segpose.__version__ in r.output


def test_plugins_table_and_json_list_every_plugin() -> None:
    reg = segpose.get_registry()
    r = CliRunner().invoke(main, ["plugins", "--json"])
    assert r.exit_code == 0, r.output
    data = json.loads(r.stdout)
    listed = {(p["kind"], p["name"]) for p in data["plugins"]}
    expected = {(i.kind, i.name) for i in reg.all()}
    assert expected <= listed and ("prefilter", "median") in listed
    for p in data["plugins"]:
        assert {"kind", "name", "version", "origin", "parameters"} <= set(p)
    r = CliRunner().invoke(main, ["plugins"])
    assert r.exit_code == 0
    assert (
        "median" in r.stdout and "segpose-median:median" in r.stdout and "window_s=0.05" in r.stdout
    )


def test_console_script_runs() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "segpose.cli", "--version"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert segpose.__version__ in out.stdout
