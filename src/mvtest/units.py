"""Unit conversions at the edges. Inside mvtest everything is SI (N, N·m, m/s², Hz, rad/s).

rpm and g appear only at the edges (configs, CLI, tables), and names carry them
(``speed_rpm``, ``sensitivity_mV_per_g``).
"""

from __future__ import annotations

import math

import numpy as np

#: Standard gravity, m/s² (exact by definition, CGPM 1901).
STANDARD_GRAVITY = 9.80665


def rpm_to_hz(speed_rpm):
    """Spin speed in rpm to rotation frequency in Hz (rev/s)."""
    return np.asarray(speed_rpm, dtype=float) / 60.0 if np.ndim(speed_rpm) else speed_rpm / 60.0


def hz_to_rpm(freq_hz):
    """Rotation frequency in Hz to spin speed in rpm."""
    return np.asarray(freq_hz, dtype=float) * 60.0 if np.ndim(freq_hz) else freq_hz * 60.0


def rpm_to_rad_s(speed_rpm):
    """Spin speed in rpm to angular speed in rad/s."""
    factor = 2.0 * math.pi / 60.0
    return np.asarray(speed_rpm, dtype=float) * factor if np.ndim(speed_rpm) else speed_rpm * factor


def rad_s_to_rpm(omega_rad_s):
    """Angular speed in rad/s to spin speed in rpm."""
    factor = 60.0 / (2.0 * math.pi)
    if np.ndim(omega_rad_s):
        return np.asarray(omega_rad_s, dtype=float) * factor
    return omega_rad_s * factor
