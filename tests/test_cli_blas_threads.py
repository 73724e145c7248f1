"""The gearhbm command pins BLAS to one thread unless the user chose a count."""
import os
import subprocess
import sys

PROBE = ("import os; from gearhbm.cli import main; main(['list']); "
         "print('THREADS', os.environ.get('OPENBLAS_NUM_THREADS'), os.environ.get('MKL_NUM_THREADS'))")


def _threads(env):
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True).stdout
    return next(line for line in out.splitlines() if line.startswith("THREADS")).split()[1:]


def test_one_blas_thread_by_default():
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    assert _threads(env) == ["1", "1"]


def test_a_users_thread_count_is_kept():
    env = dict(os.environ, OPENBLAS_NUM_THREADS="2", MKL_NUM_THREADS="3")
    assert _threads(env) == ["2", "3"]


def test_not_changed_after_numpy_has_loaded():
    env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}
    probe = "import numpy; " + PROBE
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True).stdout
    assert "THREADS None None" in out
