"""Keyboard teleop keys as ROS ``teleop_twist_keyboard`` users know them, plus power and mapping.

```
Moving around:              Holonomic (shift):
   u    i    o                 U    I    O
   j    k    l                 J    K    L
   m    ,    .                 M    <    >
i / ,  forward / backward      j / l  rotate left / right     k or space: stop
q / z  all speeds +-10 %       w / x  linear speed +-10 %     e / c  angular speed +-10 %
p / P  servo power on / off    r / R  mapping start / stop    Ctrl-C or Ctrl-D: quit
anything else: stop
```

The pure state machine here maps keys to the held command; the terminal and the loop are elsewhere.
"""

from __future__ import annotations

from dataclasses import dataclass

HELP = __doc__.split("```")[1].strip("\n")

# key -> (x, y, turn) multipliers of (linear, linear, angular) speed, as teleop_twist_keyboard
MOVE_BINDINGS: dict[str, tuple[int, int, int]] = {
    "i": (1, 0, 0), "o": (1, 0, -1), "j": (0, 0, 1), "l": (0, 0, -1),
    "u": (1, 0, 1), ",": (-1, 0, 0), ".": (-1, 0, 1), "m": (-1, 0, -1),
    "O": (1, -1, 0), "I": (1, 0, 0), "J": (0, 1, 0), "L": (0, -1, 0),
    "U": (1, 1, 0), "<": (-1, 0, 0), ">": (-1, -1, 0), "M": (-1, 1, 0),
}  # fmt: skip
# key -> (linear factor, angular factor)
SPEED_BINDINGS: dict[str, tuple[float, float]] = {
    "q": (1.1, 1.1), "z": (0.9, 0.9), "w": (1.1, 1.0), "x": (0.9, 1.0), "e": (1.0, 1.1), "c": (1.0, 0.9),
}  # fmt: skip
STOP_KEYS = ("k", " ", "K")
QUIT_KEYS = ("\x03", "\x04")  # Ctrl-C, Ctrl-D (raw mode delivers them as characters)


@dataclass
class TeleopState:
    """What the keys have set so far: held body velocity, speeds, power, mapping, quit."""

    linear_mps: float = 0.10
    angular_rad_s: float = 0.5
    max_linear_mps: float = 0.25
    max_angular_rad_s: float = 1.0
    direction: tuple[int, int, int] = (0, 0, 0)  # held (x, y, turn) multipliers
    power: bool = True
    mapping: bool = True
    quit: bool = False

    @property
    def vx(self) -> float:
        """Held forward speed [m/s]."""
        return self.direction[0] * self.linear_mps

    @property
    def vy(self) -> float:
        """Held leftward speed [m/s]."""
        return self.direction[1] * self.linear_mps

    @property
    def wz(self) -> float:
        """Held yaw rate [rad/s], counter-clockwise positive."""
        return self.direction[2] * self.angular_rad_s

    def press(self, key: str) -> str:
        """Apply one key; returns a short description of what it did (for the status line)."""
        if key in QUIT_KEYS:
            self.quit = True
            return "quit"
        if key in MOVE_BINDINGS:
            self.direction = MOVE_BINDINGS[key]
            return f"walk vx={self.vx:+.2f} vy={self.vy:+.2f} wz={self.wz:+.2f}"
        if key in SPEED_BINDINGS:
            fl, fa = SPEED_BINDINGS[key]
            self.linear_mps = min(self.linear_mps * fl, self.max_linear_mps)
            self.angular_rad_s = min(self.angular_rad_s * fa, self.max_angular_rad_s)
            # a held motion keeps its direction at the new speed, as teleop_twist_keyboard does
            return f"speed {self.linear_mps:.3f} m/s, turn {self.angular_rad_s:.3f} rad/s"
        if key == "p":
            self.power = True
            return "servo power on"
        if key == "P":
            self.power, self.direction = False, (0, 0, 0)
            return "servo power off"
        if key == "r":
            self.mapping = True
            return "mapping started"
        if key == "R":
            self.mapping = False
            return "mapping stopped"
        self.direction = (0, 0, 0)  # k, space and anything else: stop
        return "stop"

