"""A command the suite forks warm exits with the status it would have, whatever other threads do."""

import multiprocessing
import threading

import warm_processes


def test_a_warm_commands_exit_status_is_read_only_by_the_thread_that_runs_it(tmp_path):
    script = tmp_path / "exit_3.py"
    script.write_text("import sys, time\ntime.sleep(0.2)\nsys.exit(3)\n")
    argv = ["python", str(script)]
    assert warm_processes.runs_warm(argv, None), "the fork server is not running: this test would prove nothing"
    listed, stop = [], threading.Event()

    def poll_every_child():  # what multiprocessing.Process.start() does in whichever thread calls it
        while not stop.is_set():
            listed.extend(multiprocessing.active_children())

    poller = threading.Thread(target=poll_every_child)
    poller.start()
    try:
        codes = [warm_processes.run(argv, timeout=120).returncode for _ in range(5)]
    finally:
        stop.set()
        poller.join()
    assert codes == [3] * 5  # the old harness read 255 for 2 of these 5 (126 of 200 in a stress run)
    assert listed == [], "another thread polled a warm command and could have read its exit status first"
