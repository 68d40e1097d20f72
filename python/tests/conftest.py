"""Shared helpers of the binding's tests: the repository's files and the command line."""

import csv
import os
import pathlib
import shutil
import subprocess

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "scenarios" / "replay-example"


def read_csv(path):
    """A CSV file's header and its rows of text cells."""
    with open(path, newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


def cli_command():
    """How to run the command line: $VISLINK_CLI if set, else `cargo run --release`."""
    given = os.environ.get("VISLINK_CLI")
    if given:
        return [given]
    if shutil.which("cargo") is None:
        pytest.skip("neither $VISLINK_CLI nor cargo: the command line cannot be run")
    return ["cargo", "run", "--release", "--quiet", "--bin", "vislink", "--"]


def run_cli(*args):
    """Runs the command line from the repository's root; its completed process."""
    return subprocess.run(
        cli_command() + [str(a) for a in args],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )


@pytest.fixture
def example():
    """The bundled replay example: (setup, log)."""
    return EXAMPLE / "setup.toml", EXAMPLE / "log.csv"
