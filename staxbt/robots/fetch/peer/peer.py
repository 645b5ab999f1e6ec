"""The peer as a whole: the rosbridge server, the simulated Fetch and the valve node on CAN.

The valve sits on an in-process python-can ``virtual`` bus, served to other processes with the
**socketcand** protocol on loopback (TCP): python-can's ``socketcand`` interface speaks it, it
crosses processes without kernel ``vcan`` (impossible on CI machines), and unlike
``udp_multicast`` it needs no multicast route on the loopback device.
"""

from __future__ import annotations

import shlex
from collections.abc import Callable
from pathlib import Path

import numpy as np

from staxbt.config import Config
from staxbt.robots.fetch.calibration import Calibration
from staxbt.robots.fetch.peer.fetch_sim import FAULTS, FetchSim
from staxbt.robots.fetch.peer.rosbridge import RosbridgeServer
from staxbt.robots.fetch.peer.valve_node import FAULTS as VALVE_FAULTS
from staxbt.robots.fetch.peer.valve_node import serve_valve
from staxbt.world.scene import Scene

CAN_CHANNEL = "valve"


class Peer:
    """A simulated Fetch and valve on 127.0.0.1 (``port`` 0: any free port)."""

    def __init__(self, config: Config, scene: Scene, *, port: int = 9090, can_port: int = 0,
                 rate: float = 1.0, faults: frozenset[str] = frozenset(),
                 missing: frozenset[str] = frozenset(),
                 log: Callable[[str], None] = lambda line: print(line, flush=True)) -> None:
        unknown = sorted(set(faults) - set(FAULTS))
        if unknown:
            raise ValueError(f"unknown fault(s) {', '.join(unknown)}")
        self.config, self.log = config, log
        self.port, self.can_port = port, can_port
        self.faults = faults
        self.server = RosbridgeServer("127.0.0.1", port)
        self.sim = FetchSim(config, scene, self.server, rate=rate,
                            faults=frozenset(f for f in faults if f not in VALVE_FAULTS),
                            missing=missing, log=log)
        self.valve = None
        self.can_server = None

    def start(self) -> None:
        fc = self.config.fetch
        self.port = self.server.start()
        self.valve, self.can_server = serve_valve(
            self.can_port, frozenset(f for f in self.faults if f in VALVE_FAULTS),
            self.sim.sealed, channel=CAN_CHANNEL, hold_kpa=fc.hold_kpa, part_kpa=fc.part_kpa,
            evacuation_s=fc.evacuation_s, host_timeout_s=fc.valve_timeout)
        self.can_port = self.can_server.port
        self.sim.valve = self.valve
        self.sim.start()

    @property
    def bridge_url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    @property
    def can_spec(self) -> str:
        return f"socketcand:127.0.0.1:{self.can_port}:{CAN_CHANNEL}"

    def write_calibration(self, path: Path) -> Calibration:
        """The shelf's true pose in the peer's odom frame, as a calibration file (for runs
        that skip ``calibrate``; ``calibrate`` against the peer measures the same)."""
        calibration = Calibration(np.linalg.inv(self.sim.shelf_odom), "odom", "peer", 0.0)
        calibration.save(path)
        return calibration

    def command(self, calibration: Path) -> str:
        """The exact command that runs a trial against this peer."""
        return (f"python -m staxbt.run --robot fetch --bridge {self.bridge_url} --can "
                f"{self.can_spec} --calibration {shlex.quote(str(calibration))}")

    def stop(self) -> str:
        """Stop everything; the valve's state at the end, as one line."""
        report = self.valve_report()
        self.sim.stop()
        if self.can_server is not None:
            self.can_server.stop()
        if self.valve is not None:
            self.valve.stop()
        self.server.stop()
        return report

    def valve_report(self) -> str:
        v = self.valve
        if v is None:
            return "peer: valve not started"
        held = self.sim.world.held
        return (f"peer: valve vacuum={'on' if v.vacuum else 'off'} pressure={v.pressure_kpa:.1f} "
                f"kPa holding={held or 'nothing'} commands={len(v.command_log)}")
