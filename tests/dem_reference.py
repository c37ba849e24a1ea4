"""Slow, obvious references for the DEM tests (plain NumPy / Python, O(N^2)).

Nothing here imports ``granflow.dem``: :class:`ReferenceDEM` is the model of docs/dem.md
written again from the formulas, all pairs every step, no neighbour list, no slots, no
blocks, no threads, disks always in id order.
"""

import math

import numpy as np


def brute_force_pairs(x, y, radius, L_x, extra, n_flow):
    """All pairs i < j (not both wall disks) with centre distance < r_i + r_j + extra.

    Minimum image in x (period ``L_x``), no periodicity in y.
    """
    x = np.asarray(x)
    y = np.asarray(y)
    r = np.asarray(radius)
    n = len(x)
    out = set()
    for i in range(n):
        for j in range(i + 1, n):
            if i >= n_flow and j >= n_flow:
                continue
            dx = x[j] - x[i]
            dx -= L_x * round(dx / L_x)
            dy = y[j] - y[i]
            if math.hypot(dx, dy) < r[i] + r[j] + extra:
                out.add((i, j))
    return out


class ReferenceDEM:
    """Disks ordered flowing (``nf``), bottom wall (``nb``), top wall; periodic in x.

    Contact law (docs/dem.md): delta = r_p + r_q - |x_q - x_p|, n from p to q, t = (-n_y, n_x);
    v_c = v_p - v_q + (w_p r_p + w_q r_q) t; F_n = k_n delta + gamma_n v_c.n with
    gamma_n = -2 ln e_n / sqrt(pi^2 + ln^2 e_n) sqrt(k_n m_eff) (m_eff = m_p against a wall
    disk); spring xi += (v_c.t) dt while in contact, 0 out of it; F_t = -k_t xi - gamma_t v_t
    truncated at mu |F_n| (then xi = -(F_t + gamma_t v_t) / k_t). Force on p -F_n n + F_t t,
    torque r F_t on both. Velocity Verlet with forces from the half-step velocities; the top
    wall moves at (V_top, dH/dt), dH/dt = (P_w - P0) L_x / g_p from the forces at the start of
    the step (explicit Euler). Forces are computed once at construction, as the DEM does.
    """

    def __init__(self, *, x, y, vx, vy, omega, radius, mass, n_flow, n_bottom, L_x, k_n, k_t,
                 e_n, mu, gamma_t, P0, g_p, V_top, dt, H):  # fmt: skip
        f = lambda a: np.array(a, float)  # noqa: E731
        self.x, self.y, self.vx, self.vy = f(x) % L_x, f(y), f(vx), f(vy)
        self.omega, self.r, self.m = f(omega), f(radius), f(mass)
        self.nf, self.it0, n = n_flow, n_flow + n_bottom, len(self.x)
        self.vx[n_flow:], self.vy[n_flow:], self.omega[n_flow:] = 0.0, 0.0, 0.0
        self.vx[self.it0 :] = V_top
        self.y[self.it0 :] = H
        self.L, self.kn, self.kt, self.mu, self.gt, self.dt = L_x, k_n, k_t, mu, gamma_t, dt
        self.P0, self.g_p, self.V_top, self.H, self.shift = P0, g_p, V_top, H, 0.0
        self.x0top = self.x[self.it0 :].copy()
        le = math.log(e_n)
        self.c_damp = -2.0 * le / math.sqrt(math.pi**2 + le**2)
        i, j = np.triu_indices(n, 1)
        keep = i < n_flow  # wall-wall pairs never interact
        self.i, self.j = i[keep], j[keep]
        self.xi = np.zeros(len(self.i))
        self.forces()

    def forces(self):
        """Forces ``fx, fy``, torques and the pair table at the current state."""
        i, j, L = self.i, self.j, self.L
        dx = self.x[j] - self.x[i]
        dx -= L * np.round(dx / L)
        dy = self.y[j] - self.y[i]
        d = np.hypot(dx, dy)
        delta = self.r[i] + self.r[j] - d
        on = delta > 0
        nx, ny = dx / d, dy / d
        cvx, cvy = self.vx[i] - self.vx[j], self.vy[i] - self.vy[j]
        vn = cvx * nx + cvy * ny
        vt = -cvx * ny + cvy * nx + self.omega[i] * self.r[i] + self.omega[j] * self.r[j]
        mi, mj = self.m[i], self.m[j]
        meff = np.where(j < self.nf, mi * mj / (mi + mj), mi)
        fn = np.where(on, self.kn * delta + self.c_damp * np.sqrt(self.kn * meff) * vn, 0.0)
        self.xi = np.where(on, self.xi + vt * self.dt, 0.0)
        ft = np.where(on, -self.kt * self.xi - self.gt * vt, 0.0)
        slide = np.abs(ft) > self.mu * np.abs(fn)
        ft = np.where(slide, np.sign(ft) * self.mu * np.abs(fn), ft)
        if self.kt > 0:
            self.xi = np.where(slide, -(ft + self.gt * vt) / self.kt, self.xi)
        px, py = -fn * nx - ft * ny, -fn * ny + ft * nx  # on i by j
        n = len(self.x)
        self.fx, self.fy, self.torque, self.scale = (np.zeros(n) for _ in range(4))
        for arr, vi, vj in ((self.fx, px, -px), (self.fy, py, -py),
                            (self.torque, self.r[i] * ft, self.r[j] * ft)):  # fmt: skip
            np.add.at(arr, i, vi)
            np.add.at(arr, j, vj)
        np.add.at(self.scale, i, np.hypot(px, py))  # the size of what each disk's sum adds up
        np.add.at(self.scale, j, np.hypot(px, py))
        self.pairs = dict(p=i[on], q=j[on], fn=fn[on], ft=ft[on], overlap=delta[on])

    def _half_kick(self):
        nf, h = self.nf, 0.5 * self.dt
        self.vx[:nf] += h * self.fx[:nf] / self.m[:nf]
        self.vy[:nf] += h * self.fy[:nf] / self.m[:nf]
        self.omega[:nf] += h * self.torque[:nf] / (0.5 * self.m[:nf] * self.r[:nf] ** 2)

    def step(self):
        """One velocity-Verlet step (the wall law first, from the forces of the last step)."""
        L, dt, nf, it0 = self.L, self.dt, self.nf, self.it0
        p_w = self.fy[it0:].sum() / L
        vh = 0.0 if math.isinf(self.g_p) else (p_w - self.P0) * L / self.g_p
        self.H += vh * dt
        self.shift = (self.shift + self.V_top * dt) % L
        self._half_kick()
        self.x[:nf] = (self.x[:nf] + self.vx[:nf] * dt) % L
        self.y[:nf] += self.vy[:nf] * dt
        self.x[it0:] = (self.x0top + self.shift) % L
        self.y[it0:] = self.H
        self.vy[it0:] = vh
        self.forces()
        self._half_kick()


def damped_oscillator_restitution(c: float) -> float:
    """Velocity ratio after one contact of m x'' = -k x - c sqrt(k m) x' started at x = 0.

    The solution x = v0/w_d exp(-zeta w0 t) sin(w_d t), zeta = c/2, w_d = w0 sqrt(1 - zeta^2),
    returns to x = 0 at t = pi / w_d with velocity -v0 exp(-zeta w0 pi / w_d).
    """
    zeta = 0.5 * c
    return math.exp(-math.pi * zeta / math.sqrt(1.0 - zeta * zeta))


def integrate_oscillator(c: float, steps: int = 200_000) -> float:
    """The same restitution by RK4 on x'' = -x - c x' (k = m = 1) until x returns to 0."""
    h = 10.0 / steps

    def acc(x, v):
        return -x - c * v

    x, v = 0.0, 1.0
    for _ in range(steps):
        k1x, k1v = v, acc(x, v)
        k2x, k2v = v + 0.5 * h * k1v, acc(x + 0.5 * h * k1x, v + 0.5 * h * k1v)
        k3x, k3v = v + 0.5 * h * k2v, acc(x + 0.5 * h * k2x, v + 0.5 * h * k2v)
        k4x, k4v = v + h * k3v, acc(x + h * k3x, v + h * k3v)
        xn = x + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
        vn = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if xn < 0.0:  # crossed zero: interpolate the velocity linearly at x = 0
            return -(v + (vn - v) * x / (x - xn))
        x, v = xn, vn
    raise RuntimeError("the oscillator did not return to x = 0")
