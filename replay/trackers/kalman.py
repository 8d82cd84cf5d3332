"""A constant-velocity Kalman filter on a 2D position, in plain numpy (fusion; issue 10).

State ``[x, y, vx, vy]`` in the odom frame (metres, m/s); the measurement is the position.
The process noise is white acceleration with spectral density ``q = accel_std^2``
(Bar-Shalom, Estimation with Applications to Tracking and Navigation, 6.2.2):

    F = [[I, dt I], [0, I]],   Q = q [[dt^3/3 I, dt^2/2 I], [dt^2/2 I, dt I]].
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]

H = np.hstack([np.eye(2), np.zeros((2, 2))])


def chi2_2dof(p: float) -> float:
    """The chi-square quantile with 2 degrees of freedom: -2 ln(1 - p)."""
    return -2.0 * math.log1p(-p)


def transition(dt_s: float, accel_std_mps2: float) -> tuple[FloatArray, FloatArray]:
    """F and Q of the constant-velocity model over ``dt_s``."""
    i2 = np.eye(2)
    f = np.block([[i2, dt_s * i2], [np.zeros((2, 2)), i2]])
    q = accel_std_mps2**2
    qm = q * np.block([[dt_s**3 / 3.0 * i2, dt_s**2 / 2.0 * i2], [dt_s**2 / 2.0 * i2, dt_s * i2]])
    return f, qm


@dataclass(frozen=True, eq=False)
class CvState:
    """A filter's mean (4,) and covariance (4, 4)."""

    x: FloatArray
    P: FloatArray

    @property
    def position(self) -> FloatArray:
        return self.x[:2]

    @property
    def velocity(self) -> FloatArray:
        return self.x[2:]

    @staticmethod
    def start(xy: npt.ArrayLike, pos_std_m: float, vel_std_mps: float) -> CvState:
        """At rest at ``xy`` with the given uncertainties."""
        x = np.zeros(4)
        x[:2] = np.asarray(xy, dtype=np.float64).reshape(2)
        var = [pos_std_m**2, pos_std_m**2, vel_std_mps**2, vel_std_mps**2]
        return CvState(x, np.diag(var))

    def predict(self, dt_s: float, accel_std_mps2: float, *, max_pos_std_m: float = math.inf,
                max_speed_mps: float = math.inf) -> CvState:
        """x <- F x, P <- F P F^T + Q; the position variance is capped at ``max_pos_std_m``^2."""
        f, q = transition(max(dt_s, 0.0), accel_std_mps2)
        x = f @ self.x
        p = f @ self.P @ f.T + q
        cap = max_pos_std_m**2
        trace_pos = 0.5 * (p[0, 0] + p[1, 1])
        if trace_pos > cap:
            p = p.copy()
            p[:2, :] *= math.sqrt(cap / trace_pos)
            p[:, :2] *= math.sqrt(cap / trace_pos)
        speed = float(np.hypot(x[2], x[3]))
        if speed > max_speed_mps:
            x = x.copy()
            x[2:] *= max_speed_mps / speed
        return CvState(x, p)

    def innovation_cov(self, meas_std_m: float) -> FloatArray:
        """S = H P H^T + R, the covariance of a position measurement's innovation."""
        return self.P[:2, :2] + meas_std_m**2 * np.eye(2)

    def mahalanobis2(self, xy: npt.ArrayLike, meas_std_m: float) -> FloatArray:
        """(z - Hx)^T S^-1 (z - Hx) for (N, 2) positions z."""
        z = np.asarray(xy, dtype=np.float64).reshape(-1, 2) - self.x[:2]
        s_inv = np.linalg.inv(self.innovation_cov(meas_std_m))
        return np.einsum("ni,ij,nj->n", z, s_inv, z)

    def update(self, xy: npt.ArrayLike, meas_std_m: float) -> CvState:
        """The Kalman update with a position measurement (Joseph form, for symmetry)."""
        z = np.asarray(xy, dtype=np.float64).reshape(2)
        s = self.innovation_cov(meas_std_m)
        k = self.P @ H.T @ np.linalg.inv(s)
        x = self.x + k @ (z - H @ self.x)
        ikh = np.eye(4) - k @ H
        p = ikh @ self.P @ ikh.T + k @ (meas_std_m**2 * np.eye(2)) @ k.T
        return CvState(x, p)

    def stopped(self, vel_std_mps: float) -> CvState:
        """The same position with zero velocity and a fresh velocity uncertainty (lost target)."""
        x = self.x.copy()
        x[2:] = 0.0
        p = self.P.copy()
        p[2:, :] = 0.0
        p[:, 2:] = 0.0
        p[2, 2] = p[3, 3] = vel_std_mps**2
        return CvState(x, p)
