"""The process pool of engine.parallel lets its process exit whatever its workers were
doing when the pool was left (a worker terminated in the middle of sending a result used
to leave the pool's manager thread reading for ever, and the CLI hung at exit)."""
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_leaving_the_pool_mid_result_lets_the_process_exit(tmp_path):
    marker = tmp_path / "sent"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, str(ROOT / "tests" / "pool_half_result.py"), str(marker)],
                          env=env, capture_output=True, text=True, timeout=60)
    assert marker.exists()  # the worker did send half a result
    assert proc.returncode == 0 and "left the pool" in proc.stdout, proc.stderr
