"""An example user controller: a PID on the position (the worked example of docs/controllers.md).

Name it in a scenario as::

    controller:
      type: controller.pid:PositionPID
      params: {Kp: 300.0, Ki: 100.0, Kd: 10.0}
    sensing: {mode: differentiator, L: 1000.0}
"""

from __future__ import annotations

from .base import Controller, ControlOutput, Measurement, Reference
from .sensing import Sensing


class PositionPID(Controller):
    """PID on the position error with conditional-integration anti-windup::

        e = y_ref - y,   e' = dy_ref - v_hat
        u = clip(Kp*e + Ki*I + Kd*e', -u_max, u_max),   I_{k+1} = I_k + Ts*e_k

    where the integral is frozen while the command is saturated in the direction the error would
    push it further. ``y`` and ``v_hat`` come from the sensing chain (ideal by default).

    Parameters
    ----------
    Ts
        sampling period (s); the factory passes the scenario's.
    Kp, Ki, Kd
        gains in V/m, V/(m s), V s/m.
    u_max
        command limit (V).
    sensing
        the sensing chain (the factory builds it from the scenario's ``sensing`` mapping).
    """

    def __init__(
        self,
        Ts: float,
        Kp: float = 300.0,
        Ki: float = 100.0,
        Kd: float = 10.0,
        u_max: float = 10.0,
        sensing: Sensing | None = None,
    ) -> None:
        if not Ts > 0.0:
            raise ValueError(f"Ts must be > 0, got {Ts!r}")
        self.Ts = float(Ts)
        self.Kp, self.Ki, self.Kd = float(Kp), float(Ki), float(Kd)
        self.u_max = float(u_max)
        self.sensing = sensing if sensing is not None else Sensing("ideal", Ts=self.Ts)
        self.integral = 0.0

    def reset(self) -> None:
        self.sensing.reset()
        self.integral = 0.0

    def step(self, t: float, measured: Measurement, reference: Reference) -> ControlOutput:
        y, v_hat, a_hat, _, _ = self.sensing.measure(measured)
        e = reference.y - y
        u = self.Kp * e + self.Ki * self.integral + self.Kd * (reference.dy - v_hat)
        u_max = self.u_max
        if u > u_max:
            u = u_max
            if e < 0.0:
                self.integral += self.Ts * e
        elif u < -u_max:
            u = -u_max
            if e > 0.0:
                self.integral += self.Ts * e
        else:
            self.integral += self.Ts * e
        return ControlOutput(u, v_hat=v_hat, a_hat=a_hat)
