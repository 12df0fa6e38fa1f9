"""tests/warm_cli.py: a command forked from the warm server behaves as the same command in a fresh interpreter."""

import os
import signal
import subprocess
import sys
import time

import pytest

import warm_cli

pytestmark = pytest.mark.skipif(not warm_cli.enabled(), reason="WBC_TEST_WARM=0: every command runs cold")


def _both(argv, **kw):
    warm = warm_cli.run(argv, capture_output=True, text=True, timeout=300, **kw)
    cold = subprocess.run(argv, capture_output=True, text=True, timeout=300, **kw)
    for p in (warm, cold):  # what importing pybullet prints, once per interpreter (the server's, not the fork's)
        p.stderr = "".join(x for x in p.stderr.splitlines(True) if not x.startswith("pybullet build time:"))
    return warm, cold


def test_output_and_status_match_a_fresh_interpreter(tmp_path):
    # the composed config on stdout, byte for byte, and a bad value's one error line and status 2
    warm, cold = _both([sys.executable, "-m", "wbc.run", "--cfg", "job", "reward=baseline", "env=corridor"])
    assert warm.returncode == cold.returncode == 0 and warm.stdout == cold.stdout and "joint_limit" in warm.stdout
    warm, cold = _both([sys.executable, "-m", "wbc.run", "agent.lr=-1", f"hydra.run.dir={tmp_path}/run"])
    assert warm.returncode == cold.returncode == 2
    assert warm.stderr == cold.stderr and warm.stderr.startswith("error: agent.lr")
    # the working directory and the environment are the caller's, as given
    warm, cold = _both([sys.executable, "-m", "wbc.evaluate", "run=missing"], cwd=tmp_path,
                       env=dict(os.environ, WBC_WARM_PROBE="1"))
    assert warm.returncode == cold.returncode == 2 and warm.stderr == cold.stderr and "missing" in warm.stderr


def test_forked_command_is_a_process_of_its_own(tmp_path, monkeypatch):
    # its own pid, signalled like a subprocess: SIGKILL reads as -9
    p = warm_cli.popen([sys.executable, "-m", "wbc.run", "--help"], stdout=subprocess.DEVNULL)
    assert p.pid != os.getpid() and p.wait(timeout=300) == 0
    p = warm_cli.popen([sys.executable, "-m", "wbc.run", "budget=smoke", "progress=false", "budget.frames=100000",
                        f"hydra.run.dir={tmp_path}/run"], stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    time.sleep(0.5)
    p.kill()
    assert p.wait(timeout=60) == -signal.SIGKILL
    # an unknown module: python's line and status 1; an uncaught exception: its traceback, status 1, the output
    # printed before it, and an atexit handler run
    warm, cold = _both([sys.executable, "-m", "wbc.no_such_module"])
    assert warm.returncode == cold.returncode == 1 and warm.stderr == cold.stderr and "No module named" in warm.stderr
    (tmp_path / "wbc_boom.py").write_text("import atexit\natexit.register(print, 'atexit ran')\nprint('before')\n"
                                          "raise RuntimeError('boom')\n")
    monkeypatch.setattr(warm_cli, "MODULES", ("wbc.", "wbc_boom"))
    warm, cold = _both([sys.executable, "-m", "wbc_boom"], cwd=tmp_path)
    assert warm.returncode == cold.returncode == 1 and warm.stdout == cold.stdout == "before\natexit ran\n"
    assert warm.stderr.splitlines()[-1] == cold.stderr.splitlines()[-1] == "RuntimeError: boom"
    with pytest.raises(subprocess.TimeoutExpired):
        warm_cli.run([sys.executable, "-m", "wbc.run", "budget=smoke", "budget.frames=100000"], timeout=0.5,
                     capture_output=True)
