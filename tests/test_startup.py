"""Start-up without CasADi (issue 16): the CLI's help, a scenario's validation and the service's
first responses need no symbolic layer, so none of them imports it (``idopt._lazy``). Each check
runs in a fresh interpreter: the rest of the suite has long imported CasADi in this one."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHECK = """
import contextlib, io, json, sys
from idopt.cli import main
loaded = {}
with contextlib.redirect_stdout(io.StringIO()):
    try:
        main(["--help"])
    except SystemExit:
        pass
loaded["idopt --help"] = "casadi" in sys.modules
with contextlib.redirect_stdout(io.StringIO()):
    code = main(["validate", sys.argv[1]])
loaded["idopt validate"] = "casadi" in sys.modules
from fastapi.testclient import TestClient
from idopt.api.main import create_app
with TestClient(create_app(), base_url="http://127.0.0.1") as client:
    statuses = [client.get(path).status_code for path in ("/healthz", "/", "/api/scenarios", "/api/runs")]
loaded["the service's first responses"] = "casadi" in sys.modules
print(json.dumps({"loaded": loaded, "validate": code, "statuses": statuses}))
"""


def test_help_validate_and_the_first_responses_do_not_import_casadi(tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("IDOPT_")}
    done = subprocess.run(
        [sys.executable, "-W", "ignore", "-c", CHECK, str(ROOT / "scenarios" / "cstr_paper.yaml")],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=tmp_path,
        env={**env, "IDOPT_DATA_DIR": str(tmp_path / "data")},
    )
    assert done.returncode == 0, done.stderr[-2000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["validate"] == 0 and out["statuses"] == [200, 200, 200, 200]
    assert out["loaded"] == {name: False for name in out["loaded"]}, out["loaded"]
