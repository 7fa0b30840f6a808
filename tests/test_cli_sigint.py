"""A command started with SIGINT ignored (a shell's background job: `nohup argus up &`, a CI
runner's script) still stops on SIGINT, the way `argus up` and the tests stop it, with its
summary. Before services/cli.py took SIGINT back, `argus watch` ignored it and ran until killed."""

from __future__ import annotations

import signal
import subprocess
import time

from tests.support import REPO, argus_cmd, mesh_env


def test_a_command_started_with_sigint_ignored_still_stops_on_sigint() -> None:
    proc = subprocess.Popen(
        argus_cmd("watch", "argus/sigint-probe/**", "--timeout", "120"), env=mesh_env(), cwd=REPO,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),  # as a background job starts
    )
    try:
        deadline = time.monotonic() + 60  # half the watch's own timeout: an ignored SIGINT fails here
        while proc.poll() is None and time.monotonic() < deadline:
            proc.send_signal(signal.SIGINT)  # again until it lands after start-up
            try:
                proc.wait(timeout=0.5)
            except subprocess.TimeoutExpired:
                pass
        rc = proc.poll()
        assert rc is not None, "argus watch ignored SIGINT for 60 s"
    finally:
        if proc.poll() is None:
            proc.kill()
        _, err = proc.communicate(timeout=10)
    assert rc in (0, 130), (rc, err[-2000:])
    assert "Traceback" not in err, err[-2000:]


def test_main_called_with_a_list_leaves_the_callers_sigint_alone(capsys) -> None:
    """`main([...])` from a caller's program (a list, not this process's command line) does not
    touch the caller's signal handlers."""
    from services import cli

    before = signal.getsignal(signal.SIGINT)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        try:
            cli.main(["--help"])
        except SystemExit:
            pass
        assert "usage" in capsys.readouterr().out
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)
