"""Run as a script by tests/test_pool_exit.py: leave engine.parallel's pool while a worker
has sent part of a result (its result pipe holds a header and less than the body)."""
import os
import struct
import sys
import time

from modsynth.engine import parallel

POOL = {}


def half_result(marker: str) -> None:
    """In the worker: half a message on the pool's result pipe, then stall."""
    writer = POOL["results"]._writer
    writer._send(struct.pack("!i", 1000) + b"x" * 10)  # a 1000-byte message cut after 10
    open(marker, "w").close()
    time.sleep(60)


if __name__ == "__main__":
    marker = sys.argv[1]
    with parallel.executor_for({}, 2) as ex:
        POOL["results"] = ex._result_queue  # before the first submit forks the workers
        ex.submit(half_result, marker)
        while not os.path.exists(marker):
            time.sleep(0.01)
    print("left the pool", flush=True)
