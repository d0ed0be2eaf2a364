"""Run ``plan-mission`` in a subprocess capped at 4 GB of address space, many times cheaply.

:class:`CappedPlanner` starts one worker process (``RLIMIT_AS`` = :data:`CAP_BYTES`)
that imports the CLI once; each :meth:`CappedPlanner.run` forks a child of it that runs
``plan-mission`` with the given arguments in the given folder, with its stdout and stderr
in files and a wall-time limit (SIGKILL), and reports its exit status, stderr, peak
resident memory and wall time. The cap applies to each child (inherited), so a plan that
tries to take more memory fails there (MemoryError) and not on the machine.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

CAP_BYTES = 4 * 1024**3
REPO = Path(__file__).resolve().parents[3]

WORKER = textwrap.dedent(r"""
    import json, os, resource, signal, sys, tempfile, threading, time
    cap = int(sys.argv[1])
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
    import mission.cli.plan as plan_cli
    print(json.dumps({"ready": True}), flush=True)
    for line in sys.stdin:
        req = json.loads(line)
        err = tempfile.NamedTemporaryFile(delete=False, suffix=".err")
        out = tempfile.NamedTemporaryFile(delete=False, suffix=".out")
        t0 = time.monotonic()
        pid = os.fork()
        if pid == 0:
            try:
                os.chdir(req["cwd"])
                os.dup2(err.fileno(), 2)
                os.dup2(out.fileno(), 1)
                sys.stderr = open(2, "w", closefd=False)
                sys.stdout = open(1, "w", closefd=False)
                rc = plan_cli.main(req["args"])
            except SystemExit as e:
                rc = e.code if isinstance(e.code, int) else 2
            except BaseException:
                import traceback
                traceback.print_exc()
                rc = 99
            sys.stdout.flush(); sys.stderr.flush()
            os._exit(rc)
        killer = threading.Timer(req["timeout_s"], os.kill, (pid, signal.SIGKILL))
        killer.start()
        _, status, usage = os.wait4(pid, 0)
        killer.cancel()
        rc = os.waitstatus_to_exitcode(status)
        res = {"rc": rc, "stderr": open(err.name).read(), "stdout": open(out.name).read(),
               "maxrss_mb": usage.ru_maxrss / 1024, "wall_s": time.monotonic() - t0}
        os.unlink(err.name); os.unlink(out.name)
        print(json.dumps(res), flush=True)
""")


@dataclass(frozen=True)
class Result:
    rc: int
    stderr: str
    stdout: str
    maxrss_mb: float
    wall_s: float

    @property
    def err_lines(self) -> list[str]:
        return [line for line in self.stderr.splitlines() if line.strip()]


class CappedPlanner:
    def __init__(self, *, cap_bytes: int = CAP_BYTES) -> None:
        env = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}
        self.proc = subprocess.Popen([sys.executable, "-c", WORKER, str(cap_bytes)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, env=env, cwd=str(REPO))
        assert json.loads(self.proc.stdout.readline())["ready"]

    def run(self, args: list[str], *, cwd: Path, timeout_s: float = 90.0) -> Result:
        self.proc.stdin.write(json.dumps({"args": [str(a) for a in args], "cwd": str(cwd),
                                          "timeout_s": timeout_s}) + "\n")
        self.proc.stdin.flush()
        return Result(**json.loads(self.proc.stdout.readline()))

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=10)
