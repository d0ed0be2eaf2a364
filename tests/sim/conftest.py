"""Fixtures of the simulator tests (helpers are in sim_testkit.py)."""

from __future__ import annotations

import asyncio
import concurrent.futures

import pytest
import pytest_asyncio

from sim_testkit import next_base_port


@pytest.fixture
def base_port() -> int:
    return next_base_port()


@pytest_asyncio.fixture
async def big_executor():
    """MAVSDK runs every blocking call in the loop's default executor (min(32, cpus+4)
    threads: 6 on 2 cores); four vehicles' waits would starve it, so give it more."""
    loop = asyncio.get_running_loop()
    ex = concurrent.futures.ThreadPoolExecutor(max_workers=48, thread_name_prefix="mavsdk")
    loop.set_default_executor(ex)
    yield ex
    ex.shutdown(wait=False, cancel_futures=True)


