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


def test_the_notebook_runs_from_any_directory(tmp_path):
    # From a folder with nothing of the repository: the data is vislink.data_path()'s.
    done = subprocess.run(
        [sys.executable, EXAMPLES / "notebook.py", "nb.png"],
        capture_output=True,
        text=True,
        cwd=tmp_path,
    )
    assert done.returncode == 0, done.stderr
    assert "check_feature: {'rate':" in done.stdout
    assert (tmp_path / "nb.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_data_path_holds_the_bundled_examples():
    import vislink

    replay = vislink.data_path()
    assert (replay / "log.csv").read_text() == (EXAMPLES.parents[1] / "scenarios" / "replay-example" / "log.csv").read_text()
    assert (vislink.data_path("calibrated-example") / "camera.yaml").is_file()
    with pytest.raises(vislink.VislinkError, match="`example`"):
        vislink.data_path("nothing")
