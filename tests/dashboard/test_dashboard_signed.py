"""The dashboard on a signed fabric (workers with trusted keys): with the operator's key it
loads, replaces and unloads specs the workers run, each entry signed as `argus spec load`
signs it; without a key its load is refused and the page is told why; a key file others can
read is refused at start."""

from __future__ import annotations

import functools
import time
from pathlib import Path

from services.common import signing
from services.monitor import client
from services.secure.material import write_private
from tests.support import Proc, argus_cmd, free_port, run, wait_until

from .test_dashboard_api import http

GOOD = """\
input Double alt from telemetry position.rel_alt
output Int count = count[-1|0] + 1
"""
BETTER = GOOD + "output Bool high = alt[0] > 100.0\n"


def _keys(root: Path) -> tuple[Path, Path, str]:
    key = signing.new_key()
    (root / "trusted").mkdir(parents=True, mode=0o700)
    priv = write_private(root / "operator.key", signing.private_pem(key))
    write_private(root / "trusted" / "operator.pub", signing.public_pem(key.public_key()))
    return priv, root / "trusted", signing.key_id(key.public_key())


def _dashboard(env: dict) -> tuple[Proc, str]:
    port = free_port()
    dash = Proc(argus_cmd("dashboard", "--listen", f"127.0.0.1:{port}"), env)
    assert dash.wait_for(lambda out: any("dashboard on" in ln for ln in out), 60), dash.diagnostics()
    return dash, f"http://127.0.0.1:{port}"


def _spec_state(session, name: str) -> tuple[str | None, int | None]:
    for st in client.workers_status(session, timeout=1.0).values():
        info = ((st.get("info") or {}).get("specs") or {}).get(name)
        if info:
            return info.get("state"), info.get("version")
    return None, None


_until = functools.partial(wait_until, every=0.2)  # each poll asks the workers (tests/support.py)


def _load(base: str, source: str) -> dict:
    """POST /api/spec until a registry holder is reachable (the mesh forms under load)."""
    deadline = time.monotonic() + 60
    while True:
        code, body = http("POST", base + "/api/spec", {"source": source, "filename": "count.lola",
                                                     "vehicle": "v1", "placement": "any"})
        assert code == 200, body
        if body["ok"] or time.monotonic() > deadline or "signing key" in body["message"]:
            return body
        time.sleep(1.0)


def test_a_signed_fabric_runs_what_the_dashboard_loads_with_the_operators_key(mesh, session, tmp_path) -> None:
    priv, trusted, kid = _keys(tmp_path / "keys")
    worker = Proc(argus_cmd("monitor", "--id", "w1", "--placement", "ground", "--trusted-keys", str(trusted),
                            "--state", str(tmp_path / "state")), mesh)
    procs = [worker]
    try:
        assert worker.wait_for(lambda out: any("ready" in ln for ln in out), 60), worker.diagnostics()
        # without a key: refused by the workers, and the answer says why
        bare, bare_base = _dashboard(mesh)
        procs.append(bare)
        body = _load(bare_base, GOOD)
        assert body["ok"] is False and "signing key" in body["message"], body
        assert _spec_state(session, "count") == (None, None)
        _until(lambda: client.workers_status(session, timeout=1.0).get("w1", {}).get("counters", {})
               .get("registry_refused", 0) >= 1, 30, "the worker counting the unsigned entry", worker.diagnostics)
        # with the operator's key: signed, held, running
        signed, base = _dashboard({**mesh, signing.ENV_KEY: str(priv)})
        procs.append(signed)
        assert any(f"signed by {kid}" in ln for ln in signed.out), signed.out
        body = _load(base, GOOD)
        assert body["ok"] is True and body["version"] == 1, body
        entries, _ = client.fetch(session, "count")
        assert entries["count"]["signer"] == kid
        _until(lambda: _spec_state(session, "count") == ("running", 1), 60, "count v1 running", worker.diagnostics)
        # replace: a new signed version runs
        body = _load(base, BETTER)
        assert body["ok"] is True and body["version"] == 2, body
        _until(lambda: _spec_state(session, "count") == ("running", 2), 60, "count v2 running", worker.diagnostics)
        # unload: a signed tombstone (a bare delete is refused on a signed fabric)
        code, body = http("DELETE", base + "/api/spec/count")
        assert code == 200 and body["ok"] is True, body
        _until(lambda: _spec_state(session, "count") == (None, None), 60, "count unloaded", worker.diagnostics)
        entries, _ = client.fetch(session, "count")
        assert entries["count"]["deleted"] and entries["count"]["signer"] == kid
    finally:
        for p in procs:
            p.stop()


def test_a_signing_key_others_can_read_is_refused_at_start(mesh, tmp_path) -> None:
    key = tmp_path / "operator.key"
    key.write_bytes(signing.private_pem(signing.new_key()))
    key.chmod(0o644)
    out = run(argus_cmd("dashboard", "--listen", f"127.0.0.1:{free_port()}", "--signing-key", str(key)),
              env=mesh, timeout=60)
    assert out.returncode == 2
    assert "signing key" in out.stderr and "chmod 600" in out.stderr
