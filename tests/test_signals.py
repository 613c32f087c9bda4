"""SIGINT and SIGTERM stop every command within about a second, also when it was started
with SIGINT ignored (in the background, under nohup or a batch system): exit status 130
and 143, one line of message, no worker process left."""

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


def _run_and_signal(args, delay, sig, cwd, ignore_sigint):
    def pre():  # the children of the tests start with default handling otherwise
        signal.signal(signal.SIGINT, signal.SIG_IGN if ignore_sigint else signal.SIG_DFL)

    p = subprocess.Popen([sys.executable, "-m", "msopt", *args], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, cwd=cwd, preexec_fn=pre)
    time.sleep(delay)
    kids = subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True, text=True)
    t = time.perf_counter()
    p.send_signal(sig)
    _, err = p.communicate(timeout=60)
    return p.returncode, time.perf_counter() - t, err, [int(x) for x in kids.stdout.split()]


def _alive(pids):
    return [k for k in pids if (Path("/proc") / str(k)).exists()
            and "Z" not in (Path("/proc") / str(k) / "stat").read_text().split()[2]]


@pytest.mark.parametrize("sig, code, word, ignore", [
    (signal.SIGTERM, 143, "terminated", False),
    (signal.SIGINT, 130, "interrupted", True),
])
def test_compare_stops_on_a_signal(tmp_path, sig, code, word, ignore):
    rc, dt, err, kids = _run_and_signal(
        ("compare", "ha145b", "--lags", "2:9", "--jobs", "2", "--varpro-max-iter", "0"), 5.0,
        sig, tmp_path, ignore)
    assert rc == code and dt < 2.0, (rc, dt, err)
    assert err.strip().splitlines()[-1].startswith(f"msopt: {word}")
    assert "Traceback" not in err
    time.sleep(0.5)
    assert _alive(kids) == []


def test_sigterm_inside_the_nlp_solve(tmp_path):
    rc, dt, err, _ = _run_and_signal(
        ("fit", "ha145b", "--method", "nlp", "--free-roots", "--lags", "8", "--starts", "3",
         "--varpro-max-iter", "0", "--out", "fit.npz"), 3.0, signal.SIGTERM, tmp_path, False)
    assert rc == 143 and dt < 2.0, (rc, dt, err)
    assert "msopt: terminated (SIGTERM" in err and "Traceback" not in err
    assert not (tmp_path / "fit.npz").exists()


def test_sigterm_stops_a_build_and_keeps_the_previous_outputs(tmp_path):
    rc, dt, err, _ = _run_and_signal(("build", "--out", "b"), 3.0, signal.SIGTERM, tmp_path,
                                     True)
    assert rc == 143 and dt < 2.0, (rc, dt, err)
    assert "msopt: terminated" in err and "Traceback" not in err
    assert not (tmp_path / "b" / "summary.json").exists()
