"""The real-recording study (`python/examples/tum_blackouts.py`) on the committed TUM fr1/rpy
excerpt: OpenCV's KLT tracks, blackouts, the plain scheme and the filter against where KLT
found the points, and against holding the last pixel."""

import json
import os
import re
import subprocess
import sys

import pytest

from conftest import ROOT

pytest.importorskip("cv2")

SCRIPT = ROOT / "python" / "examples" / "tum_blackouts.py"
LINE = re.compile(
    r"^(?P<label>[^:]+): blackout error median (?P<median>[\d.]+) px, p90 (?P<p90>[\d.]+) px"
    r" over (?P<tracks>\d+) tracks; flagged (?P<flagged>\d+) of (?P<observations>\d+)"
    r" observations .*?(?P<rss>[\d.]+ MB resident|resident set unknown)$"
)


def vislink_binary():
    """The command line's executable: $VISLINK_CLI, or cargo's release build of it."""
    given = os.environ.get("VISLINK_CLI")
    if given:
        return given
    build = subprocess.run(
        ["cargo", "build", "--release", "--quiet", "--bin", "vislink", "--message-format=json"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert build.returncode == 0, build.stderr
    for line in build.stdout.splitlines():
        message = json.loads(line)
        if message.get("executable") and message["target"]["name"] == "vislink":
            return message["executable"]
    pytest.fail("cargo built no `vislink` executable")


@pytest.mark.timeout(600)
def test_blackouts_on_the_committed_excerpt():
    run = subprocess.run(
        [sys.executable, str(SCRIPT), "--vislink", vislink_binary(), "--noise", "3,0.2"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    rows = {}
    held = None
    for line in run.stdout.splitlines():
        if line.startswith("holding the last pixel"):
            held = float(re.search(r"median ([\d.]+) px", line)[1])
        match = LINE.match(line)
        if match:
            rows[match["label"]] = match
    assert {"rk4", "exact", "ekf (features_px = 3, inputs_rel = 0.2)"} <= rows.keys(), run.stdout
    rk4, exact = float(rows["rk4"]["median"]), float(rows["exact"]["median"])
    ekf = float(rows["ekf (features_px = 3, inputs_rel = 0.2)"]["median"])
    # The camera turns by some 300 px during the blackout; the reconstruction follows the
    # points to a few pixels, the two exact-to-rounding schemes alike, the filter within 10 %.
    assert held is not None and held > 100.0
    assert rk4 < 6.0 and rk4 < held / 30.0
    assert abs(exact - rk4) < 1e-6 + 1e-3 * rk4
    assert ekf < 1.1 * rk4
    assert int(rows["rk4"]["tracks"]) >= 50
    for match in rows.values():
        if match["rss"].endswith("MB resident"):
            assert float(match["rss"].split()[0]) < 200.0
