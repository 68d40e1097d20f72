"""vislink.replay releases the GIL: another Python thread runs while it works."""

import pathlib
import sys
import threading
import time

import vislink

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "examples"))
import benchmark  # noqa: E402


def test_other_threads_run_during_a_replay(tmp_path):
    log = tmp_path / "long.csv"
    benchmark.write_log(log, 50_000)
    done = threading.Event()
    took = []

    def work():
        started = time.perf_counter()
        vislink.replay(benchmark.SETUP, log)
        took.append(time.perf_counter() - started)
        done.set()

    thread = threading.Thread(target=work)
    thread.start()
    last, longest = time.perf_counter(), 0.0
    while not done.is_set():
        time.sleep(0.001)
        now = time.perf_counter()
        longest, last = max(longest, now - last), now
    thread.join()
    # Holding the GIL, the replay would stop this loop for its whole length.
    assert longest < 0.5 * took[0], (longest, took[0])
