"""Fixtures shared by every test package.

``shared_dir`` is ``../shared`` beside the repository (the paper, the Turtle Tower
model, real .plan fixtures). A user's fresh clone has no such folder: tests that need
it skip with a clear reason, except under CI (``CI=true``), where its absence fails.

``udp_base_port`` is a callable ``udp_base_port(n) -> base`` giving ``n`` consecutive
UDP ports free at the time of the call, for tests that start simulated vehicles (the
tests of several engineers or CI jobs may run at once on one machine: fixed ports such
as PX4's 14540 would cross their traffic).

Under pytest-xdist (``.ci/run`` runs two workers on the two cores), the tests that
start simulated vehicles are in two groups, each run by one worker one test at a time:
``flights`` (``tests/mission/flight``: four-vehicle fleet flights through MAVSDK) and
``sim`` (``tests/sim``: the simulator's own, mostly one or two vehicles). So at most one
fleet flight and one simulator test run at once (a flight uses about a third of a core:
its time warp holds with a planner test on the other core), and the planner and file
tests fill the rest. A plain ``pytest`` run ignores the groups.
"""

from __future__ import annotations

import os
import random
import socket
import time
from pathlib import Path
from typing import Callable

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("COLONY_SHARED", REPO.parent / "shared"))
DATA = Path(__file__).resolve().parent / "data"


#: Test folders whose tests start simulated vehicles, and their xdist group (see the
#: module docstring).
VEHICLE_GROUPS = {Path(__file__).resolve().parent / "mission" / "flight": "flights",
                  Path(__file__).resolve().parent / "sim": "sim"}


def pytest_collection_modifyitems(config, items) -> None:
    for item in items:
        path = Path(str(item.path)).resolve()
        for folder, group in VEHICLE_GROUPS.items():
            if path.is_relative_to(folder):
                item.add_marker(pytest.mark.xdist_group(group))


@pytest.fixture(scope="session")
def shared_dir() -> Path:
    if SHARED.is_dir():
        return SHARED
    msg = f"{SHARED} is missing: it holds the paper's models and real .plan fixtures"
    if os.environ.get("CI", "").lower() == "true":
        pytest.fail(msg + " (CI=true, so this is an error)")
    pytest.skip(msg)


@pytest.fixture(scope="session")
def data_dir() -> Path:
    return DATA


def free_udp_base_port(n: int, *, start: int = 20000, stop: int = 32000) -> int:
    """A base port with ``n`` consecutive UDP ports free on every interface now.

    Ports are drawn at random in ``[start, stop)``, below Linux's ephemeral range
    (32768+), so two test processes rarely try the same ones; each candidate run is
    checked by binding it. Racy by nature (a port may be taken between this check and
    the simulator's bind), but the random draw makes a clash unlikely.
    """
    rng = random.Random(os.getpid() * 7919 + time.monotonic_ns())
    for _ in range(200):
        base = rng.randrange(start, stop - n)
        socks = []
        try:
            for p in range(base, base + n):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("0.0.0.0", p))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError(f"no {n} consecutive free UDP ports in [{start}, {stop})")


@pytest.fixture(scope="session")
def udp_base_port() -> Callable[[int], int]:
    """``udp_base_port(n)``: the first of ``n`` consecutive free UDP ports (see
    :func:`free_udp_base_port`); call it once per fleet started."""
    return free_udp_base_port
