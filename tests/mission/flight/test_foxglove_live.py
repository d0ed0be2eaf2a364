"""The live view in Foxglove (``fly-mission --sim --foxglove PORT``) and the scene in the
flight log, on a small box mission flown by four simulated ArduCopters (real MAVSDK, real
simulator, UDP loopback, time warp).

A WebSocket client written here from the protocol's spec (``foxglove/ws-protocol``,
``docs/spec.md``: ``serverInfo``, ``advertise``, ``subscribe``, binary message data
``0x01 | u32 subscription id | u64 log time ns | payload``) connects during the flight,
sees ``/uav1/location`` and ``/scene`` advertised, subscribes and decodes what it gets.
The SDK negotiates the protocol under its current name ``foxglove.sdk.v1``; the client
offers that and the old name ``foxglove.websocket.v1``.

The origin's heading is 30 deg, so the planning frame is not ENU: the flown ``/uav1/pose``
(ENU) must lie on the scene's ``uav1/s1/path`` (ENU) for the frames to agree.
"""

from __future__ import annotations

import asyncio
import json
import socket
import struct
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from _mission_box import box_plan, box_scenario

from mission.cli.fly import main as fly_main
from mission.cli.plan import write_mission_views
from mission.formats.export import export_missions
from mission.formats.manifest import seal_plan_set
from mission.formats.outputs import staged_output
from mission.replay.geometry import point_polyline_distance
from mission.telemetry.reader import read_flight_log, validate_flight_log

SPEEDUP = 20.0
SUBPROTOCOLS = ["foxglove.sdk.v1", "foxglove.websocket.v1"]
#: The e2e flights' tolerance for the flown path off the planned one (test_fly_e2e.py).
PATH_TOL_M = 3.0
HEADING_DEG = 30.0


def _free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def box_out(tmp_path_factory) -> Path:
    """OUT of a 4-viewpoint box mission (one ring at 8 m), planned at a turned origin."""
    out = tmp_path_factory.mktemp("live") / "out"
    plan = box_plan(n_ring=4, levels=(8.0,), roof=False)
    scenario = box_scenario(origin={"heading_deg": HEADING_DEG})
    with staged_output(out, seal=seal_plan_set) as stage:  # a plan set as plan-mission seals it
        export_missions(plan, scenario, stage)
        plan.mesh.export(stage / "model.ply", file_type="ply")
        write_mission_views(stage, plan.mesh, scenario)
    return out


class _Client:
    """A foxglove.websocket.v1 client in its own thread: subscribes to ``topics`` once
    they are advertised and keeps every message it receives (decoded JSON)."""

    def __init__(self, port: int, topics: tuple[str, ...], *, want: dict[str, int], timeout_s: float = 90.0):
        self.port, self.topics, self.want, self.timeout_s = port, topics, want, timeout_s
        self.subprotocol: str | None = None
        self.server_info: dict = {}
        self.channels: dict[str, dict] = {}
        self.received: dict[str, list[tuple[int, dict]]] = {t: [] for t in topics}
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, name="ws-client", daemon=True)

    def _run(self) -> None:
        try:
            asyncio.run(self._main())
        except BaseException as e:  # noqa: BLE001 -- reported by the test
            self.error = e

    def _done(self) -> bool:
        return all(len(self.received[t]) >= n for t, n in self.want.items())

    async def _main(self) -> None:
        import websockets

        deadline = time.monotonic() + self.timeout_s
        while True:  # the server starts with fly-mission
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{self.port}", subprotocols=SUBPROTOCOLS,
                                              max_size=None)
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                await asyncio.sleep(0.1)
        async with ws:
            self.subprotocol = ws.subprotocol
            subs: dict[int, str] = {}
            while not self._done() and time.monotonic() < deadline:
                try:
                    frame = await asyncio.wait_for(ws.recv(), timeout=max(0.1, deadline - time.monotonic()))
                except TimeoutError:
                    break
                if isinstance(frame, bytes):
                    op, sub_id, t_ns = struct.unpack_from("<BIQ", frame)
                    if op == 0x01 and sub_id in subs:
                        self.received[subs[sub_id]].append((t_ns, json.loads(frame[13:])))
                    continue
                msg = json.loads(frame)
                if msg["op"] == "serverInfo":
                    self.server_info = msg
                elif msg["op"] == "advertise":
                    new = []
                    for ch in msg["channels"]:
                        self.channels[ch["topic"]] = ch
                        if ch["topic"] in self.topics and ch["topic"] not in subs.values():
                            sid = len(subs) + 1
                            subs[sid] = ch["topic"]
                            new.append({"id": sid, "channelId": ch["id"]})
                    if new:
                        await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))


@pytest.mark.timeout(150)
def test_fly_mission_serves_foxglove_live_and_logs_the_scene(box_out, tmp_path, capsys, udp_base_port):
    port = _free_tcp_port()
    log_path = tmp_path / "flight.mcap"
    topics = ("/uav1/location", "/uav1/pose", "/scene", "/plan/uav1/path", "/events")
    n_plan_fixes = sum(1 + len(s["waypoints"]) for s in json.loads((box_out / "missions.json").read_text())
                       ["drones"][0]["sorties"])
    client = _Client(port, topics, want={"/uav1/location": 20, "/scene": 1, "/plan/uav1/path": n_plan_fixes})
    client.thread.start()
    rc = fly_main([str(box_out), "--sim", "--speedup", f"{SPEEDUP:g}", "--base-port", str(udp_base_port(4)),
                   "--log", str(log_path), "--no-live", "--foxglove", str(port)])
    client.thread.join(timeout=30)
    out = capsys.readouterr().out
    assert rc == 0, out
    assert f"ws://localhost:{port}" in out
    assert client.error is None, client.error

    # the client: protocol, channels advertised with the log's schemas, messages received
    assert client.subprotocol == "foxglove.sdk.v1"
    ch = client.channels
    assert ch["/uav1/location"]["schemaName"] == "foxglove.LocationFix"
    assert ch["/scene"]["schemaName"] == "foxglove.SceneUpdate"
    assert all(c["encoding"] == "json" and c["schemaEncoding"] == "jsonschema" for c in ch.values())
    assert {f"/uav{i}/{s}" for i in range(1, 5) for s in ("location", "pose", "battery", "photo")} <= set(ch)
    locs = client.received["/uav1/location"]
    assert len(locs) >= 20
    lat0, lon0 = (json.loads((box_out / "missions.json").read_text())["origin"][k] for k in ("lat_deg", "lon_deg"))
    assert all(abs(m["latitude"] - lat0) < 0.01 and abs(m["longitude"] - lon0) < 0.01 for _, m in locs)
    assert [t for t, _ in locs] == sorted(t for t, _ in locs)
    (_, scene_live), = client.received["/scene"][:1]
    assert len(client.received["/plan/uav1/path"]) >= n_plan_fixes

    # the flight log: the same scene, valid against its schemas, stamped at the flight's start
    flog = read_flight_log(log_path)
    assert validate_flight_log(flog) == []
    (scene_msg,) = flog.messages["/scene"]
    assert scene_msg.data == scene_live
    assert len(flog.messages["/plan/uav1/path"]) == n_plan_fixes
    first_pose = flog.drone(1, "pose")[0].log_time_ns
    assert scene_msg.log_time_ns <= first_pose
    ents = {e["id"]: e for e in scene_msg.data["entities"]}
    assert all(e["frame_id"] == flog.drone(1, "pose")[0].data["frame_id"] == "enu" for e in ents.values())

    # the frames agree: every in-air pose of each drone lies on its planned path in the scene
    for d in range(1, 5):
        path = np.array([[p["x"], p["y"], p["z"]] for p in ents[f"uav{d}/s1/path"]["lines"][0]["points"]])
        air = [m.log_time_ns for m in flog.drone(d, "armed") if m.data["in_air"]]
        poses = np.array([[m.data["pose"]["position"][c] for c in "xyz"] for m in flog.drone(d, "pose")
                          if air and m.log_time_ns >= air[0]])
        assert len(poses) > 20
        dev = point_polyline_distance(poses, path)
        assert float(dev.max()) <= PATH_TOL_M, (d, float(dev.max()))


def test_a_client_that_subscribes_late_still_gets_the_plan(box_out, tmp_path):
    """The scene is written once, before anyone connects; subscribing re-sends it."""
    from mission.flight.foxglove_live import FoxgloveLive, LiveViewParams
    from mission.formats.scene import restamp
    from mission.telemetry.plan_log import read_plan_scene, write_scene
    from mission.telemetry.writer import FlightLogWriter

    scene = restamp(read_plan_scene(box_out / "plan.mcap"), 10**18)
    n_fixes = sum(m.topic == "/plan/uav2/path" for m in scene)
    with FoxgloveLive.start(LiveViewParams(port=0)) as live, \
            FlightLogWriter(tmp_path / "log.mcap", sinks=[live]) as w:
        write_scene(w, scene)
        w.location(1, 10**18, 47.4, 8.5, 500.0)
        client = _Client(live.port, ("/scene", "/plan/uav2/path", "/uav1/location"),
                         want={"/scene": 1, "/plan/uav2/path": n_fixes}, timeout_s=20)
        client.thread.start()
        client.thread.join(timeout=30)
    assert client.error is None, client.error
    assert client.received["/scene"][0][1] == next(m.message for m in scene if m.topic == "/scene")
    assert client.received["/scene"][0][0] == 10**18
    assert len(client.received["/plan/uav2/path"]) == n_fixes
    assert client.received["/uav1/location"] == []  # telemetry is live only, never re-sent


def test_foxglove_port_in_use_is_one_line_and_exit_2(box_out, capsys):
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        rc = fly_main([str(box_out), "--sim", "--no-live", "--foxglove", str(port)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1
    assert err[0].startswith(f"fly-mission: --foxglove: cannot listen on 127.0.0.1:{port}:"), err


@pytest.mark.parametrize("argv, expect", [
    (["--foxglove", "70000"], "--foxglove: port must be in [0, 65535], got 70000"),
    (["--foxglove", "8765", "--foxglove-host", ""], "--foxglove-host: must be a host name or address"),
])
def test_foxglove_bad_options_are_one_line_and_exit_2(box_out, capsys, argv, expect):
    rc = fly_main([str(box_out), "--sim", "--no-live", *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and expect in err[0], err


def test_a_failing_sink_is_dropped_and_the_log_goes_on(tmp_path, caplog):
    from mission.telemetry.writer import FlightLogWriter

    class Broken:
        calls = 0

        def add_message(self, topic, schema_name, log_time_ns, data):
            Broken.calls += 1
            raise ConnectionError("client gone")

    got = []

    class Keeps:
        def add_message(self, topic, schema_name, log_time_ns, data):
            got.append((topic, schema_name, log_time_ns, json.loads(data)))

    with FlightLogWriter(tmp_path / "log.mcap", sinks=[Broken(), Keeps()]) as w:
        for k in range(3):
            w.battery(1, k * 10**9, 15.0, 90.0 - k)
    assert Broken.calls == 1 and "client gone" in caplog.text
    flog = read_flight_log(tmp_path / "log.mcap")
    assert [m.data for m in flog.drone(1, "battery")] == [g[3] for g in got]
    assert [(g[0], g[1], g[2]) for g in got] == [("/uav1/battery", "colony.Battery", k * 10**9) for k in range(3)]
