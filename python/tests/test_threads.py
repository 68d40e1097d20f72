"""vislink.replay and vislink.replay_streams release the GIL: another Python thread runs while they work."""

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


def test_other_threads_run_during_a_stream_replay(tmp_path):
    inputs, tracks = tmp_path / "inputs.csv", tmp_path / "tracks.csv"
    state = benchmark.initial_state()
    with open(inputs, "w") as f:
        f.write("t,v,omega,varpi,pan\n")
        for k in range(20_000):
            # Inputs slow enough that every track stays in view to the end.
            f.write(f"{k * benchmark.PERIOD!r},0.0001,0.0001,0,0\n")
    with open(tracks, "w") as f:
        f.write("t,id,X,Y,Z\n")
        for i in range(benchmark.POINTS):
            x, y, z = (float(v) for v in state[3 * i : 3 * i + 3])
            f.write(f"0,p{i},{x!r},{y!r},{z!r}\n")
    done = threading.Event()
    took = []

    def work():
        started = time.perf_counter()
        try:
            vislink.replay_streams(benchmark.SETUP, inputs, tracks)
            took.append(time.perf_counter() - started)
        finally:
            # A failed replay ends the waiting loop too; `took` then stays empty.
            done.set()

    thread = threading.Thread(target=work)
    thread.start()
    last, longest = time.perf_counter(), 0.0
    while not done.is_set():
        time.sleep(0.001)
        now = time.perf_counter()
        longest, last = max(longest, now - last), now
    thread.join()
    assert took, "the stream replay failed"
    assert longest < 0.5 * took[0], (longest, took[0])
