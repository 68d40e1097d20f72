"""The example scripts replay the bundled logs and write their plots."""

import pathlib
import subprocess
import sys

import pytest

EXAMPLES = pathlib.Path(__file__).resolve().parents[1] / "examples"


@pytest.mark.parametrize("script", ["replay_plot.py", "raw_image_plot.py"])
def test_the_plot_examples_write_a_png(tmp_path, script):
    out = tmp_path / "replay.png"
    done = subprocess.run(
        [sys.executable, EXAMPLES / script, out], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr
    assert out.stat().st_size > 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
