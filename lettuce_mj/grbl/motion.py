"""Motion as Grbl plans it, executed by the MuJoCo gantry's position actuators.

Each queued move is a straight line followed with a trapezoidal speed profile: speed up at
the acceleration limit, cruise at the feed (capped by every axis's max rate), slow down to
stop at the end, as Grbl plans a block that starts and ends at rest. A feed hold slows down
along the path at the same limit and resumes from there. Every physics step sets the
actuator targets to the profile's point, plus the force the joint's damping and inertia need
at that speed and acceleration divided by the servo gain (feed-forward), so the simulated
carriages follow the plan the way steppers follow Grbl's step pulses.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from lettuce_mj.grbl.gcode import Dwell
from lettuce_mj.sim._gl import import_mujoco

mujoco = import_mujoco()

SETTLE_MM = 0.0004  # a move has ended when the joints read as the target at Grbl's 3 decimals
SETTLE_SPEED_MM_S = 0.1
MAX_SETTLE_S = 1.0


class Axes:
    """The gantry's slide joints ``x``, ``y`` and, when the model has it, ``z``, in mm."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        self.model, self.data = model, data
        joint, actuator = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_ACTUATOR
        self.names = [n for n in "xyz" if mujoco.mj_name2id(model, joint, n) >= 0]
        ids = [mujoco.mj_name2id(model, joint, n) for n in self.names]
        self._qpos = model.jnt_qposadr[ids]
        self._dof = model.jnt_dofadr[ids]
        self._ctrl = np.array([mujoco.mj_name2id(model, actuator, n) for n in self.names])
        self._kp = model.actuator_gainprm[self._ctrl, 0]
        inertia = np.zeros((model.nv, model.nv))
        mujoco.mj_forward(model, data)
        mujoco.mj_fullM(model, data, inertia)  # slide joints in a chain: constant, armature included
        self._mass = inertia[self._dof, self._dof]
        self.count = len(self.names)
        ranges = np.zeros((3, 2))
        ranges[: self.count] = model.jnt_range[ids] * 1000.0
        self.range_mm = ranges

    def position_mm(self) -> np.ndarray:
        """(x, y, z) mm read from the joints; z is 0 when the model has no z joint."""
        position = np.zeros(3)
        position[: self.count] = self.data.qpos[self._qpos] * 1000.0
        return position

    def speed_mm_s(self) -> float:
        return float(np.abs(self.data.qvel[self._dof]).max() * 1000.0)

    def command(self, position_mm: np.ndarray, velocity_mm_s: np.ndarray, accel_mm_s2: np.ndarray) -> None:
        """Set the actuator targets for the planned point, with damping and inertia fed forward."""
        n = self.count
        force = self.model.dof_damping[self._dof] * velocity_mm_s[:n] + self._mass * accel_mm_s2[:n]
        self.data.ctrl[self._ctrl] = (position_mm[:n] + force / self._kp) / 1000.0


@dataclass
class Segment:
    """A straight move from ``start`` to ``end`` (mm) at up to ``speed`` mm/s, ``accel`` mm/s²."""

    start: np.ndarray
    end: np.ndarray
    speed: float
    accel: float
    travelled: float = 0.0
    velocity: float = 0.0
    last_accel: float = 0.0

    @classmethod
    def plan(
        cls, start: np.ndarray, end: np.ndarray, feed_mm_s: float, max_rate: np.ndarray, max_accel: np.ndarray
    ) -> Segment:
        """Cap the feed and the acceleration by each axis's limits along the line's direction."""
        direction = np.abs(end - start) / max(np.linalg.norm(end - start), 1e-12)
        moving = direction > 1e-9
        speed = min(feed_mm_s, *(max_rate[moving] / direction[moving])) if moving.any() else feed_mm_s
        accel = min(max_accel[moving] / direction[moving]) if moving.any() else 1.0
        return cls(start, end, speed, accel)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(self.end - self.start))

    @property
    def unit(self) -> np.ndarray:
        return (self.end - self.start) / max(self.length, 1e-12)

    def advance(self, dt: float, hold: bool) -> bool:
        """One time step along the profile; True once the end is reached."""
        remaining = self.length - self.travelled
        wanted = 0.0 if hold else min(self.speed, np.sqrt(2.0 * self.accel * remaining))
        step = self.accel * dt
        velocity = (
            min(wanted, self.velocity + step) if wanted > self.velocity else max(wanted, self.velocity - step)
        )
        self.last_accel = (velocity - self.velocity) / dt
        self.velocity = velocity
        if remaining <= velocity * dt or remaining < 1e-6:
            self.travelled, self.velocity, self.last_accel = self.length, 0.0, 0.0
            return True
        self.travelled += velocity * dt
        return False

    def point(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(position, velocity, acceleration) of the plan now."""
        unit = self.unit
        return self.start + unit * self.travelled, unit * self.velocity, unit * self.last_accel


class MotionQueue:
    """Grbl's planner buffer and stepper: queued moves and dwells, run one physics step at a time."""

    CAPACITY = 15  # blocks Grbl's planner holds (it reports ``Bf:15,...`` when empty)

    def __init__(self, axes: Axes) -> None:
        self.axes = axes
        self.queue: deque[Segment | Dwell] = deque()
        self.current: Segment | Dwell | None = None
        self.dwell_left_s = 0.0
        self.settle_s = 0.0
        self.hold = False
        self.reference_mm = axes.position_mm()

    def free(self) -> int:
        """Free planner blocks (none while an arc's segments fill more than the planner)."""
        return max(self.CAPACITY - len(self.queue), 0)

    @property
    def busy(self) -> bool:
        """Something queued, running, or the carriages still settling onto the last target."""
        if self.queue or self.current is not None:
            return True
        return self.settle_s < MAX_SETTLE_S and not self._settled()

    @property
    def moving(self) -> bool:
        """A move is queued, running or settling (a dwell alone is not motion)."""
        segments = any(isinstance(item, Segment) for item in (self.current, *self.queue))
        return segments or (not isinstance(self.current, Dwell) and self.busy)

    @property
    def moving_speed_mm_s(self) -> float:
        return self.current.velocity if isinstance(self.current, Segment) else 0.0

    def add(self, item: Segment | Dwell) -> None:
        self.queue.append(item)

    def stopped(self) -> bool:
        """True when a feed hold has brought the plan to rest."""
        return self.moving_speed_mm_s == 0.0

    def clear(self) -> None:
        """Drop everything (a reset or an alarm): the carriages are told to stay where they are."""
        self.queue.clear()
        self.current, self.hold = None, False
        self.reference_mm = self.axes.position_mm()
        zero = np.zeros(3)
        self.axes.command(self.reference_mm, zero, zero)

    def at_rest(self) -> bool:
        """The carriages stand at the plan's current point."""
        return self._settled()

    def step(self) -> None:
        """Advance the plan by one physics time step and step MuJoCo."""
        model, data = self.axes.model, self.axes.data
        dt = model.opt.timestep
        if self.current is None and self.queue and not self.hold:
            self.current = self.queue.popleft()
            self.settle_s = 0.0  # even if it ends in this step, the carriages have to get there
            if isinstance(self.current, Dwell):
                self.dwell_left_s = self.current.seconds
        zero = np.zeros(3)
        if isinstance(self.current, Segment):
            done = self.current.advance(dt, self.hold)
            position, velocity, accel = self.current.point()
            self.reference_mm = position
            self.axes.command(position, velocity, accel)
            if done:
                self.current = None
        else:
            self.axes.command(self.reference_mm, zero, zero)
            if isinstance(self.current, Dwell) and not self.hold:
                self.dwell_left_s -= dt
                if self.dwell_left_s <= 0:
                    self.current = None
        mujoco.mj_step(model, data)
        if self.current is not None or self.queue:
            self.settle_s = 0.0
        elif self.settle_s < MAX_SETTLE_S:  # once settled, the move is over (no re-checking)
            self.settle_s = MAX_SETTLE_S if self._settled() else self.settle_s + dt

    def _settled(self) -> bool:
        error = np.abs(self.axes.position_mm() - self.reference_mm).max()
        return error <= SETTLE_MM and self.axes.speed_mm_s() < SETTLE_SPEED_MM_S
