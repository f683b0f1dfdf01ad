"""Attitude kinematics of the REMUS in the NED convention: rotations, Euler angles and their rates.

The attitude is the ZYX (yaw-pitch-roll) Euler triple (φ, θ, ψ) of the rotation body (FSD) → earth (NED),

    R(φ, θ, ψ) = R_z(ψ) R_y(θ) R_x(φ)                              ((6.3), its typo in row 2 corrected)

which is ``scipy.spatial.transform.Rotation.from_euler("ZYX", [ψ, θ, φ])`` (intrinsic, upper-case axes). The
Euler angles move with the body rates ω = (p, q, r) as (φ̇, θ̇, ψ̇) = T(φ, θ) ω (6.4); scipy has no helper for
T, so :func:`euler_rates` is the one place it is written.

Array-valued conversions (a trajectory's quaternions, a batch of matrices) go through scipy
(:func:`quat_ned`, :func:`rotations_ned`). The two conversions the vehicle makes at every control step or
right-hand-side evaluation, :func:`rotation_ned` and :func:`euler_from_rotation`, are closed-form scalar
formulas instead: a scipy ``Rotation`` costs 50-120 µs to build and read here, several physics steps' worth.
The tests check both against scipy's ``Rotation`` on random attitudes.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

__all__ = ["euler_from_rotation", "euler_rates", "quat_ned", "rotation_ned", "rotations_ned"]


def rotation_ned(phi: float, theta: float, psi: float) -> np.ndarray:
    """R = R_z(ψ) R_y(θ) R_x(φ), body (FSD) → NED, shape (3, 3) (6.3).

    Equal to ``Rotation.from_euler("ZYX", [psi, theta, phi]).as_matrix()`` (to rounding); closed form because it
    runs at every right-hand-side evaluation of the reference ODE and at every control step.

    Parameters
    ----------
    phi, theta, psi : float
        Roll, pitch and yaw, rad.
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    return np.array(
        [
            [cp * ct, -sp * cf + cp * st * sf, sp * sf + cp * st * cf],
            [sp * ct, cp * cf + sp * st * sf, -cp * sf + sp * st * cf],
            [-st, ct * sf, ct * cf],
        ]
    )


def euler_from_rotation(R: np.ndarray) -> tuple[float, float, float]:
    """ZYX Euler angles (φ, θ, ψ), rad, of R (body → NED, shape (3, 3)); θ in [−π/2, π/2], φ and ψ in (−π, π].

    Equal to ``Rotation.from_matrix(R).as_euler("ZYX")[::-1]`` away from θ = ±π/2 (gimbal lock); closed form
    because the vehicle reads its state at every control step.
    """
    phi = math.atan2(R[2, 1], R[2, 2])
    theta = -math.asin(max(-1.0, min(1.0, R[2, 0])))
    psi = math.atan2(R[1, 0], R[0, 0])
    return phi, theta, psi


def euler_rates(phi: float, theta: float, p: float, q: float, r: float) -> tuple[float, float, float]:
    """(φ̇, θ̇, ψ̇) = T(φ, θ) (p, q, r), rad/s, the Euler-angle rates of the body rates (6.4).

    T(φ, θ) = [[1, sφ tθ, cφ tθ], [0, cφ, −sφ], [0, sφ/cθ, cφ/cθ]]; singular at θ = ±π/2.

    Parameters
    ----------
    phi, theta : float
        Roll and pitch, rad.
    p, q, r : float
        Body angular rates (FSD axes), rad/s.
    """
    cf, sf = math.cos(phi), math.sin(phi)
    ct, tt = math.cos(theta), math.tan(theta)
    return (p + (sf * q + cf * r) * tt, cf * q - sf * r, (sf * q + cf * r) / ct)


def _zyx(phi: np.ndarray, theta: np.ndarray, psi: np.ndarray) -> Rotation:
    angles = np.stack([np.ravel(psi), np.ravel(theta), np.ravel(phi)], axis=1).astype(float)
    return Rotation.from_euler("ZYX", angles)


def rotations_ned(phi: np.ndarray, theta: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """R(φ_k, θ_k, ψ_k) for K attitudes (rad, each shape (K,)), through scipy; shape (K, 3, 3)."""
    return _zyx(phi, theta, psi).as_matrix()


def quat_ned(phi: np.ndarray, theta: np.ndarray, psi: np.ndarray) -> np.ndarray:
    """Unit quaternions (x, y, z, w), scalar last, of R(φ_k, θ_k, ψ_k) (rad, each (K,)), through scipy; (K, 4).

    For MuJoCo's scalar-first order (w, x, y, z) take ``q[:, [3, 0, 1, 2]]``.
    """
    return _zyx(phi, theta, psi).as_quat()
