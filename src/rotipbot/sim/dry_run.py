"""A dry run of a real cell: its sensors live, the arm, wrist and gripper the simulator's.

The strategy then drives the real tip motors, cameras and tactile sensors through their
drivers while nothing heavy moves; simulated time is held to the wall clock so that the
real streams' timestamps and the simulated arm share one time line.
"""

from __future__ import annotations

import time

from rotipbot.hardware.interfaces import Device
from rotipbot.sim.cell import CellConfig
from rotipbot.sim.devices import SimClock
from rotipbot.sim.scenarios import SimRig


class RealTimeClock(SimClock):
    """Sleeping advances the physics, then waits until the wall has caught up with it."""

    def __init__(self, rig: SimRig) -> None:
        super().__init__(rig.cell)
        self._wall0 = time.monotonic() - rig.cell.time

    def sleep(self, seconds: float) -> None:
        super().sleep(seconds)
        lag = self._wall0 + self.cell.time - time.monotonic()
        if lag > 0:
            time.sleep(lag)


def simulated_motion(material: str, seed: int = 0) -> tuple[SimRig, RealTimeClock, dict[str, Device]]:
    """The simulated cell, its real-time clock and the devices that stand in for the real
    arm, wrist F/T and gripper."""
    rig = SimRig.create(CellConfig(material=material, seed=seed))
    return rig, RealTimeClock(rig), {"arm": rig.arm, "wrench": rig.wrench, "gripper": rig.gripper}
