"""What every REMUS force model shares: the :class:`VehicleModel` protocol, its math namespaces and front ends.

A force model (Prestero's :class:`~auvsim.remus.hydro.HydroModel`, Fossen's
:class:`~auvsim.remus.fossen.FossenModel`) is written once, as a static ``wrench(c, xp, u, v, w, p, q, r, gx, gy,
gz, dr, ds)``: ``c`` its flattened coefficients, ``xp`` the namespace of the elementary functions it calls. The
same source then runs

- on Python floats with :data:`SCALAR` (``math``; the MuJoCo plant's per-physics-step path, where scalar
  arithmetic is several times faster than numpy on 6-vectors), and
- on arrays with a leading batch axis with :data:`ARRAY` (numpy; the batched plant and the prediction model of
  :mod:`auvsim.remus.batch_dynamics`), the coefficients then floats (equal in every body) or (B,) arrays
  (:meth:`VehicleModel.stack`).

The force functions use no Python ``if`` on a value and no loop over values: a switch is arithmetic (a coefficient
1.0 or 0.0 times the term), a strip integral is ``xp.strip_sums``, so that a symbolic namespace (CasADi's) can
serve the same source. A namespace provides ``sqrt``, ``exp``, ``sin``, ``cos``, ``atan2(y, x)`` and
``strip_sums(xs, v, r)`` (:class:`Ops`); ``+ − ×``, unary minus and ``abs`` are the operands' own.

Nothing here imports a force model: :mod:`auvsim.remus.hydro` and :mod:`auvsim.remus.fossen` both import this
module (the dispatcher :func:`~auvsim.remus.hydro.hydro_model` is in ``hydro``, which imports ``fossen``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np

from auvsim.errors import PlantError

__all__ = [
    "ARRAY",
    "SCALAR",
    "Ops",
    "VehicleModel",
    "coriolis_rigid_body_terms",
    "gravity_direction",
    "stack_coefficients",
]


def gravity_direction(att: np.ndarray) -> tuple[float, float, float]:
    """The unit downward earth vertical in body axes, g_b = Rᵀ e_z.

    Parameters
    ----------
    att : array_like, shape (3,) or (3, 3)
        Euler angles (φ, θ, ψ) in rad (ZYX, NED), or the rotation matrix R (body → NED).

    Returns
    -------
    tuple of 3 floats
        (−sin θ, cos θ sin φ, cos θ cos φ).
    """
    a = np.asarray(att, dtype=float)
    if a.shape == (3,):
        phi, th = float(a[0]), float(a[1])
        cth = math.cos(th)
        return (-math.sin(th), cth * math.sin(phi), cth * math.cos(phi))
    if a.shape == (3, 3):
        return (float(a[2, 0]), float(a[2, 1]), float(a[2, 2]))
    raise PlantError(f"hydro: attitude must be (phi, theta, psi) shape (3,) or a rotation (3, 3), got {a.shape}")


class Ops:
    """A namespace of the elementary functions a force model's ``wrench`` calls (module docstring).

    ``strip_sums(xs, v, r)`` is the cross-flow integral's pair of sums over the strips at positions ``xs`` (m):
    (Σ |s| s, Σ x |s| s) with s = v + x r, the strips added one after the other in their order.
    """

    __slots__ = ("atan2", "cos", "exp", "name", "sin", "sqrt", "strip_sums")
    name: str
    sqrt: Callable[[Any], Any]
    exp: Callable[[Any], Any]
    sin: Callable[[Any], Any]
    cos: Callable[[Any], Any]
    atan2: Callable[[Any, Any], Any]
    strip_sums: Callable[[Any, Any, Any], tuple[Any, Any]]

    def __init__(
        self,
        name: str,
        sqrt: Callable[[Any], Any],
        exp: Callable[[Any], Any],
        sin: Callable[[Any], Any],
        cos: Callable[[Any], Any],
        atan2: Callable[[Any, Any], Any],
        strip_sums: Callable[[Any, Any, Any], tuple[Any, Any]],
    ) -> None:
        self.name, self.sqrt, self.exp, self.sin, self.cos = name, sqrt, exp, sin, cos
        self.atan2, self.strip_sums = atan2, strip_sums

    def __repr__(self) -> str:
        return f"Ops({self.name!r})"


def _strip_sums_scalar(xs: Sequence[float], v: float, r: float) -> tuple[float, float]:
    sy = 0.0
    sn = 0.0
    for x in xs:
        s = v + x * r
        t = abs(s) * s
        sy += t
        sn += x * t
    return sy, sn


def _strip_sums_array(xs: tuple[np.ndarray, np.ndarray | None], v: np.ndarray, r: np.ndarray) -> tuple[Any, Any]:
    # xs = (positions (S, 1) or (S, B), valid mask (S, B) or None): a reduction over the leading axis adds the
    # rows one after the other, as the scalar loop does
    pos, valid = xs
    s = v + pos * r
    t = np.abs(s) * s
    if valid is not None:
        t = np.where(valid, t, 0.0)
    return np.add.reduce(t, axis=0), np.add.reduce(pos * t, axis=0)


#: Python floats (``math``): the single vehicle's per-step path
SCALAR = Ops("scalar", math.sqrt, math.exp, math.sin, math.cos, math.atan2, _strip_sums_scalar)
#: numpy arrays with a leading batch axis (coefficients floats or (B,) arrays; Fossen's strips as
#: ``(positions (S, 1 | B), valid (S, B) or None)``)
ARRAY = Ops("array", np.sqrt, np.exp, np.sin, np.cos, np.arctan2, _strip_sums_array)


def coriolis_rigid_body_terms(
    m: float, r_g: Sequence[float], inertia: Sequence[float], u: Any, v: Any, w: Any, p: Any, q: Any, r: Any
) -> tuple[Any, ...]:
    """C_RB(ν) ν about the CB by entries, on floats or (B,) arrays: Newton–Euler with the CG at r_g.

    [m(ω × v + ω × (ω × r_g)); ω × (I ω) + m r_g × (ω × v)] for a diagonal inertia I about the CB.

    Parameters
    ----------
    m : float
        Mass, kg.
    r_g : sequence of 3 floats
        CG relative to the CB, m.
    inertia : sequence of 3 floats
        (I_xx, I_yy, I_zz) about the CB, kg·m².
    u, v, w, p, q, r : float or ndarray (B,)
        Body velocity, m/s and rad/s.

    Returns
    -------
    tuple of 6
        Forces (N) and moments (N·m), each of the velocities' shape.
    """
    xg, yg, zg = r_g
    Ix, Iy, Iz = inertia
    a1, a2, a3 = q * w - r * v, r * u - p * w, p * v - q * u  # ω × v
    b1, b2, b3 = q * zg - r * yg, r * xg - p * zg, p * yg - q * xg  # ω × r_g
    return (
        m * (a1 + q * b3 - r * b2),
        m * (a2 + r * b1 - p * b3),
        m * (a3 + p * b2 - q * b1),
        (Iz - Iy) * q * r + m * (yg * a3 - zg * a2),
        (Ix - Iz) * r * p + m * (zg * a1 - xg * a3),
        (Iy - Ix) * p * q + m * (xg * a2 - yg * a1),
    )


def stack_coefficients(rows: Sequence[Sequence[Any]] | Sequence[np.ndarray]) -> tuple[Any, ...]:
    """Per-body coefficient tuples (B rows of n) → n entries, each a float (equal in all bodies) or a (B,) array."""
    a = np.asarray(rows, dtype=float)
    out: list[Any] = []
    for j in range(a.shape[1]):
        col = a[:, j]
        out.append(float(col[0]) if np.all(col == col[0]) else np.ascontiguousarray(col))
    return tuple(out)


class VehicleModel(Protocol):
    """A REMUS force model: the body-frame wrench of everything but the inertia terms, plus M_RB and M_A.

    :meth:`wrench` (static) is the one source of the forces; the other members are front ends around it, with
    default implementations here that the force models inherit (they subclass this protocol explicitly and set
    :attr:`params`, :attr:`coefficients` and the class hooks ``_rigid_body``, ``_added_mass``: their module's M_RB
    and M_A functions of the parameters).
    """

    __slots__ = ("coefficients", "params")
    #: the parameter set (RemusParams or FossenParams)
    params: Any
    #: the flattened coefficients :meth:`wrench` reads, for one vehicle (floats)
    coefficients: tuple[Any, ...]

    @staticmethod
    def _rigid_body(params: Any, /) -> np.ndarray:
        """M_RB (6, 6) of a parameter set (the model module's function)."""
        raise NotImplementedError

    @staticmethod
    def _added_mass(params: Any, /) -> np.ndarray:
        """M_A (6, 6) of a parameter set (the model module's function)."""
        raise NotImplementedError

    @staticmethod
    def wrench(
        c: tuple, xp: Ops, u: Any, v: Any, w: Any, p: Any, q: Any, r: Any, gx: Any, gy: Any, gz: Any, dr: Any, ds: Any
    ) -> tuple[Any, ...]:
        """The forces and moments, on floats or on arrays of one shape (B,).

        Parameters
        ----------
        c : tuple
            :attr:`coefficients` (floats), or :meth:`stack` of B models (floats or (B,) arrays).
        xp : Ops
            The namespace of the elementary functions: :data:`SCALAR` or :data:`ARRAY`.
        u, v, w : float or ndarray (B,)
            Body-frame linear velocity relative to the water at the CB, m/s.
        p, q, r : float or ndarray (B,)
            Body-frame angular velocity, rad/s.
        gx, gy, gz : float or ndarray (B,)
            Downward vertical in body axes, :func:`gravity_direction`.
        dr, ds : float or ndarray (B,)
            Rudder (positive turns to port) and stern-plane angles, rad.

        Returns
        -------
        tuple of 6
            (X, Y, Z) in N and (K, M, N) in N·m, body frame, about the CB, each of the inputs' shape.
        """
        raise NotImplementedError

    @classmethod
    def stack(cls, models: Sequence[Any]) -> tuple[Any, ...]:
        """The coefficients of B models for :meth:`wrench` on (B,) arrays: floats where all agree, else (B,)
        arrays."""
        return stack_coefficients([m.coefficients for m in models])

    def rigid_body_mass_matrix(self) -> np.ndarray:
        """M_RB (6, 6) of :attr:`params`, kg, kg·m, kg·m²."""
        return type(self)._rigid_body(self.params)

    def added_mass_matrix(self) -> np.ndarray:
        """M_A (6, 6) of :attr:`params`, kg, kg·m, kg·m²."""
        return type(self)._added_mass(self.params)

    def scalar(
        self,
        u: float,
        v: float,
        w: float,
        p: float,
        q: float,
        r: float,
        gx: float,
        gy: float,
        gz: float,
        dr: float,
        ds: float,
    ) -> tuple[float, ...]:
        """Forces and moments from plain floats (the parameters of :meth:`wrench`): :meth:`wrench` with
        :data:`SCALAR`.

        Returns
        -------
        tuple of 6 floats
            (X, Y, Z) in N and (K, M, N) in N·m, body frame, about the CB.
        """
        return self.wrench(self.coefficients, SCALAR, u, v, w, p, q, r, gx, gy, gz, dr, ds)

    def __call__(self, nu: np.ndarray, att: np.ndarray, fins: np.ndarray) -> np.ndarray:
        """Array front end of :meth:`scalar`: ν (6,), attitude (φ, θ, ψ) or R (3, 3), fins (2,) → wrench (6,)."""
        n = np.asarray(nu, dtype=float).reshape(-1)
        if n.shape != (6,):
            raise PlantError(f"hydro: nu must have shape (6,) [u v w p q r], got {np.shape(nu)}")
        f = np.asarray(fins, dtype=float).reshape(-1)
        if f.shape != (2,):
            raise PlantError(f"hydro: fins must have shape (2,) [delta_r, delta_s] rad, got {np.shape(fins)}")
        gx, gy, gz = gravity_direction(att)
        u, v, w, p, q, r = n.tolist()
        return np.array(self.scalar(u, v, w, p, q, r, gx, gy, gz, float(f[0]), float(f[1])))
