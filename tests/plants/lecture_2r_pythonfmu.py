import math
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class Lecture2R(Fmi2Slave):
    """The lecture's planar 2R robot written by hand (closed-form M, c, g), RK4 inside."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        m1, m2, l1, _l2, d1, d2, I1, I2, g0 = 5.0, 3.0, 0.5, 0.4, 0.25, 0.2, 0.1042, 0.04, 9.81
        self.a = (I1 + m1 * d1**2 + I2 + m2 * (l1**2 + d2**2), m2 * l1 * d2, I2 + m2 * d2**2,
                  g0 * (m1 * d1 + m2 * l1), g0 * m2 * d2)
        self.q_joint1, self.q_joint2, self.dq_joint1, self.dq_joint2 = -1.0, 0.5, 0.0, 0.0
        self.tau_joint1 = self.tau_joint2 = 0.0
        self.bias_joint1 = self.bias_joint2 = 0.0
        for n in ("q_joint1", "q_joint2", "dq_joint1", "dq_joint2"):
            self.register_variable(Real(n, causality=Fmi2Causality.output))
        for n in ("tau_joint1", "tau_joint2", "bias_joint1", "bias_joint2"):
            self.register_variable(Real(n, causality=Fmi2Causality.input))

    def _f(self, x):
        a1, a2, a3, a4, a5 = self.a
        q1, q2, v1, v2 = x
        c2, s2 = math.cos(q2), math.sin(q2)
        M11, M12, M22 = a1 + 2 * a2 * c2, a3 + a2 * c2, a3
        c1 = -a2 * (2 * v1 + v2) * v2 * s2
        cc2 = a2 * v1 * v1 * s2
        g1 = a4 * math.cos(q1) + a5 * math.cos(q1 + q2)
        g2 = a5 * math.cos(q1 + q2)
        b1 = self.tau_joint1 + self.bias_joint1 - c1 - g1
        b2 = self.tau_joint2 + self.bias_joint2 - cc2 - g2
        det = M11 * M22 - M12 * M12
        return (v1, v2, (M22 * b1 - M12 * b2) / det, (M11 * b2 - M12 * b1) / det)

    def do_step(self, current_time, step_size):
        x = (self.q_joint1, self.q_joint2, self.dq_joint1, self.dq_joint2)
        n = 4
        h = step_size / n
        for _ in range(n):
            k1 = self._f(x)
            k2 = self._f([xi + h / 2 * k for xi, k in zip(x, k1)])
            k3 = self._f([xi + h / 2 * k for xi, k in zip(x, k2)])
            k4 = self._f([xi + h * k for xi, k in zip(x, k3)])
            x = [xi + h / 6 * (p + 2 * q + 2 * r + s) for xi, p, q, r, s in zip(x, k1, k2, k3, k4)]
        self.q_joint1, self.q_joint2, self.dq_joint1, self.dq_joint2 = x
        return True
