"""A feature written in Python: image points with depth, in numpy, integrated by vislink's
schemes through `vislink.Estimator.with_feature` (the book's Python chapter). Run it to see
it follow the built-in points through a blackout."""

import numpy as np

import vislink

F = 800.0


class NumpyPoints:
    """Image points with depth (X, Y, z per point, pixels and metres), in numpy."""

    def __init__(self, n, f=F):
        self.f = f
        self.dim = 3 * n
        self.hidden = [3 * i + 2 for i in range(n)]
        self.names = [f"{a}{i + 1}" for i in range(n) for a in "XYZ"]

    def check_state(self, state):
        if np.any(state[2::3] <= 0):
            raise ValueError("a point is behind the camera")

    def rate(self, state, twist):
        """The points' rates (the book's math reference, section 1), vectorized: each line is
        a handful of numpy operations over all points at once. The columns are views of the
        state (`reshape(-1, 3).T`, no copy), and the rotation's two terms that share a
        factor share it (`a = (y Ωx - x Ωy) / f`)."""
        f = self.f
        x, y, z = state.reshape(-1, 3).T
        vx, vy, vz, wx, wy, wz = twist.tolist()
        a = (y * wx - x * wy) / f
        out = np.empty_like(state)
        rx, ry, rz = out.reshape(-1, 3).T
        rx[:] = (x * vz - f * vx) / z + x * a + y * wz - f * wy
        ry[:] = (y * vz - f * vy) / z + y * a - x * wz + f * wx
        rz[:] = -vz - z * a
        return out

    def interaction(self, state):
        f = self.f
        x, y, z = state[0::3], state[1::3], state[2::3]
        zero, one = np.zeros_like(x), np.ones_like(x)
        rows = np.empty((x.size, 3, 6))
        rows[:, 0] = np.column_stack([-f / z, zero, x / z, x * y / f, -(f + x * x / f), y])
        rows[:, 1] = np.column_stack([zero, -f / z, y / z, f + y * y / f, -x * y / f, -x])
        rows[:, 2] = np.column_stack([zero, zero, -one, -z * y / f, z * x / f, zero])
        return rows.reshape(-1, 6)

    def displace(self, state, motion):
        """The state after the camera moved by `motion` (4 x 4: the new camera pose in the
        old camera frame): every point p becomes R^T (p - t)."""
        f = self.f
        x, y, z = state[0::3], state[1::3], state[2::3]
        p = np.column_stack([x * z / f, y * z / f, z])
        moved = (p - motion[:3, 3]) @ motion[:3, :3]
        out = np.empty_like(state)
        out[0::3] = f * moved[:, 0] / moved[:, 2]
        out[1::3] = f * moved[:, 1] / moved[:, 2]
        out[2::3] = moved[:, 2]
        return out


class NumpySuperScout:
    """The Super-Scout cart with its pan camera (the book's math reference, section 2), in
    numpy: inputs v, omega, varpi; configuration x, y, theta, pan."""

    inputs = ["v", "omega", "varpi"]
    configuration = ["x", "y", "theta", "pan"]

    def __init__(self, dx, cx, cy):
        self.dx, self.cx, self.cy = dx, cx, cy

    def jacobian(self, q):
        s, c = np.sin(q[3]), np.cos(q[3])
        j = np.zeros((6, 3))
        j[0] = [s, -(self.dx * c + self.cx), -self.cx]
        j[2] = [c, self.dx * s - self.cy, -self.cy]
        j[4] = [0.0, -1.0, -1.0]
        return j

    def advance(self, q, u, dt):
        v, w, p = u
        half = 0.5 * w * dt
        chord = v * dt * (np.sin(half) / half if abs(half) > 1e-12 else 1.0)
        mid = q[2] + half
        return np.array([q[0] + chord * np.cos(mid), q[1] + chord * np.sin(mid), q[2] + w * dt, q[3] + p * dt])


def main():
    robot = dict(dx=0.1, cx=0.05, cy=0.02, height=0.5)
    state = np.array([-60.0, 25.0, 3.0, 40.0, 15.0, 3.5])
    python = vislink.Estimator.with_feature(NumpyPoints(2), "superscout", "rk4", **robot)
    built_in = vislink.Estimator.from_names("superscout", 2, "rk4", F, substeps=10, **robot)
    for e in (python, built_in):
        e.initialize(0.0, state, [0.0, 0.0, 0.0, 0.0])
        for _ in range(20):
            e.predict([0.4, 0.1, -0.05], 0.05)
    print("numpy feature:", python.state)
    print("built-in:     ", built_in.state)


if __name__ == "__main__":
    main()
