"""B REMUS 100 vehicles as B free bodies of one MuJoCo model, their hydrodynamics vectorised over the bodies.

:class:`BatchVehicle` is :class:`~auvsim.remus.vehicle.RemusVehicle` B times over in one ``MjModel``: the vehicle
body of ``assets/remus100.xml`` is attached B times (``mujoco.MjSpec``, names ``remus_0`` …), with contact,
gravity and the integrator as in the asset (contact off, gravity off, Euler) and the same physics step. Between
``mj_step1`` and ``mj_step2`` of every physics step the hydrodynamic wrench (Prestero's or Fossen's) and the
implicit added mass of :mod:`auvsim.remus.vehicle` are evaluated for all bodies at once by the single vehicle's
own code on arrays of shape (B,): the force model's ``wrench`` with the :data:`~auvsim.remus.model.ARRAY`
namespace, :func:`~auvsim.remus.vehicle.added_mass_algebra` and :func:`~auvsim.remus.vehicle.wrench_in_current`,
so each body's forces are the single vehicle's to rounding (numpy's and math's elementary functions may differ in
the last bit; the tests compare them to 1e-12 of the force scale).

Layout (one free joint per body, bodies 1 … B in order): ``qpos`` is (B, 7), ``qvel`` and ``qfrc_bias`` and
``qfrc_applied`` are (B, 6) (body i's free joint at ``[6i, 6i + 6)``), ``xmat`` of body i is row i + 1 of
(nbody, 9). They are read through reshaped views and copied into (k, B) buffers, so that every operation
runs on contiguous rows.

What is shared and what is per body
-----------------------------------
Shared: the physics step, the force model (``hydrodynamics``), the outputs and the MJCF. Per body: the parameter
set (mass, inertia, coefficients, fin travel and rate: a perturbed vehicle per body through ``hydro_scale`` or its
own ``params``), the initial state ``x0`` and reset fins ``u0``, the ocean current (none, constant or Gauss–Markov),
the rate limit and the divergence bounds. Coefficients equal in every body are bound as floats, the others as
(B,) arrays.

Divergence
----------
A body whose speed or angular rate leaves its bounds (``speed_bound``, ``rate_bound``: RemusVehicle's defaults) or
whose state goes non-finite after a physics step is marked in :attr:`BatchVehicle.diverged`, with the quantity in
:attr:`~BatchVehicle.stop_reason` (``"speed"``, ``"angular_rate"``, ``"state"`` — the single vehicle's
``SimulationError.quantity`` — or ``"acceleration"``, ``"input"``, below), a message and the time, and frozen: its
velocity zeroed, its forces zero, its position kept (the one before the step when the step's is not finite).
Nothing is raised: the other bodies run on, unaffected. So that MuJoCo never sees a NaN or an acceleration
beyond its limit (its bad-qacc warning resets the *whole* data), a body whose added-mass acceleration would exceed
:data:`ACC_GUARD` is frozen before ``mj_step2`` (``"acceleration"``), a body given a non-finite command is frozen
(``"input"``), and a body reset to a state outside its bounds is diverged at once (t = 0; the single vehicle
raises at its first physics step instead). A MuJoCo warning after all that is a bug: it raises SimulationError.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from auvsim.errors import PlantError, SimulationError
from auvsim.remus.current import OceanCurrent, make_current, moving_with_water
from auvsim.remus.fossen import FossenParams
from auvsim.remus.hydro import hydro_model
from auvsim.remus.kinematics import rotation_ned
from auvsim.remus.model import ARRAY, stack_coefficients
from auvsim.remus.params import RemusParams, scale_hydro
from auvsim.remus.vehicle import (
    ASSETS,
    BODY,
    STATE_NAMES,
    STATE_UNITS,
    added_mass_algebra,
    added_mass_entries,
    apply_params,
    diverged_message,
    output_selection,
    physics_substeps,
    vehicle_params,
    wrench_in_current,
)

__all__ = ["ACC_GUARD", "BatchVehicle"]

_T6 = np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])

#: |ν̇| entries (m/s², rad/s²) of a body's added-mass acceleration beyond which it is frozen before ``mj_step2``:
#: MuJoCo resets the whole data at |q̈| > 1e10 (mjMAXVAL); 1e8 leaves room for the Coriolis part of q̈, and is
#: 10⁷ times what a REMUS within the speed and rate bounds reaches
ACC_GUARD = 1e8

#: samples of a varying current drawn per body and refill (the buffer is (bodies, _CUR_BLOCK + 1, 3))
_CUR_BLOCK = 256

#: bodies per group of the MjSpec assembly: attaching is linear in the size of the parent, so B bodies are
#: attached as ⌈√B⌉ groups of ⌈√B⌉ instead of one by one (1000 bodies: 0.1 s instead of 5 s)
_GROUP_MIN = 16

#: the MjData arena (stack) of a batch, bytes: a base plus a share per body (measured need: ≈ 0.1 kB)
_ARENA_BASE = 16 << 20
_ARENA_PER_BODY = 8 << 10


def _per_body(value: Any, B: int, what: str, scalar: tuple[type, ...]) -> list[Any]:
    """``value`` for every body: one value (an instance of ``scalar``, a mapping or None) or a sequence of B."""
    if value is None or isinstance(value, (*scalar, Mapping)):
        return [value] * B
    if isinstance(value, np.ndarray) and value.ndim == 0:
        return [value.item()] * B
    seq = list(value)
    if len(seq) != B:
        raise PlantError(f"BatchVehicle: {what} must be one value or a sequence of B = {B}, got {len(seq)}")
    return seq


def _per_body_current(current: Any, B: int) -> list[Any]:
    if current is None or isinstance(current, OceanCurrent | Mapping):
        return [current] * B
    seq = list(current)
    if len(seq) == 3 and all(isinstance(c, numbers.Real) for c in seq):  # one mean current (vN, vE, vD) for all
        return [current] * B
    if len(seq) != B:
        raise PlantError(f"BatchVehicle: current must be one current or a sequence of B = {B}, got {len(seq)}")
    return seq


def _per_body_rows(x: Any, B: int, n: int, what: str) -> np.ndarray | None:
    if x is None:
        return None
    a = np.asarray(x, dtype=float)
    if a.shape == (n,):
        a = np.tile(a, (B, 1))
    if a.shape != (B, n):
        raise PlantError(f"BatchVehicle: {what} must have shape ({n},) or (B, {n}) = ({B}, {n}), got {a.shape}")
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
        raise PlantError(f"BatchVehicle: {what} must be finite, bodies {bad.tolist()} are not")
    return a.copy()


def _build_model(B: int, xml: str | Path | None, spacing: float) -> mujoco.MjModel:
    """The MJCF's vehicle body attached B times (bodies ``remus_0`` … in order, actuators removed), on a grid."""
    path = Path(xml) if xml is not None else ASSETS / "remus100.xml"
    if not path.is_file():
        raise PlantError(f"REMUS model file not found: {path}")

    def load() -> mujoco.MjSpec:
        try:
            s = mujoco.MjSpec.from_file(str(path))
        except ValueError as exc:
            raise PlantError(f"could not load {path}: {exc}") from exc
        s.copy_during_attach = True
        # the two fin actuators have zero gain (they exist for dm_control's action spec): B copies of them would
        # cost 30 µs per body and step in the transmission, for nothing
        for a in list(s.actuators):
            s.delete(a)
        return s

    child = load()
    src = child.body(BODY)
    if src is None:
        raise PlantError(f"REMUS model {path} has no body named {BODY!r}")
    parent = load()
    parent.delete(parent.body(BODY))
    G = max(_GROUP_MIN, math.ceil(math.sqrt(B)))
    full, rest = divmod(B, G)

    def pos(row: int, col: int) -> list[float]:
        # MJCF world (north, −east, −depth): rows to the south, columns to the east
        return [-spacing * row, -spacing * col, 0.0]

    if full:
        group = load()
        group.delete(group.body(BODY))
        for s in range(G):
            group.worldbody.add_frame(pos=pos(0, s)).attach_body(src, f"v{s}_", "")
        for j in range(full):
            parent.attach(group, prefix=f"g{j}_", frame=parent.worldbody.add_frame(pos=pos(j, 0)))
    for s in range(rest):
        parent.worldbody.add_frame(pos=pos(full, s)).attach_body(src, f"r{s}_", "")
    bodies = [b for b in parent.bodies if b.name != "world"]
    if len(bodies) != B:
        raise PlantError(f"BatchVehicle: the MJCF {path} must hold one vehicle body, got {len(bodies) // max(B, 1)}")
    for i, b in enumerate(bodies):
        b.name = f"{BODY}_{i}"
    # MuJoCo's default arena grows with nv² (1.8 GB of address space at B = 1000, none of it used without
    # contacts or constraints: B = 10000 could not be allocated); the stack of a physics step needs O(nv)
    parent.memory = max(parent.memory, _ARENA_BASE + _ARENA_PER_BODY * B)
    try:
        return parent.compile()
    except ValueError as exc:
        raise PlantError(f"could not build the batch of {B} vehicles from {path}: {exc}") from exc


class BatchVehicle:
    """B REMUS vehicles as B free bodies of one MuJoCo model (no contact between them).

    Parameters
    ----------
    B : int
        Number of vehicles (≥ 1).
    params : RemusParams, FossenParams, mapping or None, or a sequence of B of them
        Each body's parameters (as :class:`~auvsim.remus.vehicle.RemusVehicle`'s ``params``).
    physics_dt : float
        MuJoCo step, s (shared).
    rate_limit : bool or sequence of B bool
        Rate-limit the fins to ``fin_rate_max`` (per body).
    x0 : array_like, shape (12,) or (B, 12), optional
        Initial NED states [x y z φ θ ψ u v w p q r]; default as RemusVehicle's (level at the origin, u = the
        parameters' trim speed, moving with the water in a current). Positions are each body's own: body i sits
        at its grid offset in the MJCF world (``spacing``) and reports its state relative to it.
    current : OceanCurrent, 3 floats, mapping or None, or a sequence of B of them
        Each body's ocean current (:func:`~auvsim.remus.current.make_current`).
    hydrodynamics : {"prestero", "fossen"}, optional
        The force model, shared (default: from the type of ``params``).
    outputs : sequence of str
        State names returned by :meth:`step` (shared).
    xml : path, optional
        The vehicle's MJCF (default ``assets/remus100.xml``).
    hydro_scale : mapping or None, or a sequence of B of them
        Prestero's perturbation per body (:func:`~auvsim.remus.params.scale_hydro`).
    u0 : array_like, shape (2,) or (B, 2), optional
        The fins at a reset, rad (default neutral, as RemusVehicle; a mission plant starts at its trim fins).
    speed_bound, rate_bound : float or (B,) array
        |v| (m/s) and |ω| (rad/s) beyond which a body is diverged (RemusVehicle's defaults).
    spacing : float
        Grid spacing of the bodies in the MJCF world, m (display only: 0 puts them all at the origin).

    Attributes
    ----------
    B : int
    physics_dt : float
    mj_model, mj_data : mujoco.MjModel, mujoco.MjData
    params : list of RemusParams or FossenParams
        The simulated parameters of each body (after ``hydro_scale``).
    diverged : ndarray, shape (B,), bool
    stop_reason : list of (str or None)
        Per body: the quantity that diverged (``"speed"``, ``"angular_rate"``, ``"state"``, ``"acceleration"``,
        ``"input"``), None while it runs.
    stop_message : list of (str or None)
        Per body: what happened, in words (``"body i: diverged at t = … s: <detail>"``).
    stop_detail : list of (str or None)
        Per body: the ``<detail>`` of :attr:`stop_message` alone (what a single vehicle's SimulationError says).
    stop_time : ndarray, shape (B,)
        Per body: the simulated time of the divergence, s (nan while it runs).
    applied_input : ndarray, shape (B, 2)
        The clipped command held over the last step, rad (``u0`` after a reset).
    u0 : ndarray, shape (B, 2)
        The reset fins, rad.
    """

    name = "remus_batch"
    input_names = ("delta_r [rad]", "delta_s [rad]")
    state_names = tuple(f"{n} [{u}]" for n, u in zip(STATE_NAMES, STATE_UNITS, strict=True))

    def __init__(
        self,
        B: int,
        params: Any = None,
        *,
        physics_dt: float = 0.01,
        rate_limit: bool | Sequence[bool] = True,
        x0: Sequence[float] | np.ndarray | None = None,
        current: Any = None,
        hydrodynamics: str | None = None,
        outputs: Sequence[str] = ("z", "theta", "psi"),
        xml: str | Path | None = None,
        hydro_scale: Mapping[str, float] | Sequence[Mapping[str, float] | None] | None = None,
        u0: Sequence[float] | np.ndarray | None = None,
        speed_bound: float | Sequence[float] | np.ndarray = 10.0,
        rate_bound: float | Sequence[float] | np.ndarray = 20.0,
        spacing: float = 2.0,
    ) -> None:
        if isinstance(B, bool) or not isinstance(B, int | np.integer) or B < 1:
            raise PlantError(f"BatchVehicle: B must be an integer ≥ 1, got {B!r}")
        self.B = B = int(B)
        if not (physics_dt > 0 and math.isfinite(physics_dt)):
            raise PlantError(f"BatchVehicle: physics_dt must be positive, got {physics_dt!r}")
        self.physics_dt = float(physics_dt)
        if not (math.isfinite(spacing) and spacing >= 0):
            raise PlantError(f"BatchVehicle: spacing must be a finite number ≥ 0 m, got {spacing!r}")
        self.outputs, self._out_idx, self.output_names = output_selection("BatchVehicle", outputs)

        self._resolve_params(params, hydro_scale, hydrodynamics)
        self._xml = xml
        self._make_currents(current)
        self._set_fins_and_states(rate_limit, speed_bound, rate_bound, x0, u0)
        m, d = self._build_mujoco(xml, float(spacing))
        self._set_forces(m, d)
        self._setup_currents()

        self._allocate()
        self._warn0 = self._warnings()
        self.reset()

    def _resolve_params(
        self, params: Any, hydro_scale: Any, hydrodynamics: str | None
    ) -> list[RemusParams | FossenParams]:
        """Each body's parameters (``hydro_scale`` applied; bodies given the same objects share one), and the one
        hydrodynamics they all use."""
        B = self.B
        plist = _per_body(params, B, "params", (RemusParams, FossenParams))
        hlist = _per_body(hydro_scale, B, "hydro_scale", ())
        resolved: list[RemusParams | FossenParams] = []
        hd: str | None = None
        cache: dict[tuple[int, int], RemusParams | FossenParams] = {}
        for p, hs in zip(plist, hlist, strict=True):
            key = (id(p), id(hs))
            if key in cache:
                resolved.append(cache[key])
                continue
            vp, hd_i = vehicle_params(p, hydrodynamics)
            if hd is None:
                hd = hd_i
            elif hd_i != hd:
                raise PlantError(f"BatchVehicle: all bodies need one hydrodynamics, got {hd!r} and {hd_i!r}")
            if hs and isinstance(vp, FossenParams):
                raise PlantError(
                    "plant.hydro_scale: the coefficient groups are Prestero's; they are not defined for "
                    "plant.hydrodynamics = 'fossen'"
                )
            sp = scale_hydro(vp, hs) if isinstance(vp, RemusParams) else vp
            cache[key] = sp
            resolved.append(sp)
        assert hd is not None
        self.hydrodynamics = hd
        self.params = resolved
        return resolved

    def _make_currents(self, current: Any) -> None:
        """Each body's current (one object per given spec), sampled at the physics step."""
        B, h = self.B, self.physics_dt
        made: dict[int, OceanCurrent | None] = {}  # one object per given spec: bodies given the same share it
        cspecs = _per_body_current(current, B)
        for c in cspecs:
            if id(c) not in made:
                made[id(c)] = make_current(c, h)
        self.current: list[OceanCurrent | None] = [made[id(c)] for c in cspecs]
        for i, c in enumerate(self.current):
            if c is not None and not c.constant and c.dt != h:
                self.current[i] = c.with_dt(h)

    def _set_fins_and_states(self, rate_limit: Any, speed_bound: Any, rate_bound: Any, x0: Any, u0: Any) -> None:
        """Fin travel and slew per body, the divergence bounds, the initial states and fins."""
        B, h, resolved = self.B, self.physics_dt, self.params
        self.fin_max = np.array([p.fin_max for p in resolved])
        rl = np.array(_per_body(rate_limit, B, "rate_limit", (bool, np.bool_)), dtype=bool)
        rates = np.array([p.fin_rate_max for p in resolved])
        self._rate_limited = rl & np.isfinite(rates)
        self._lim = np.where(self._rate_limited, rates * h, np.inf)
        self._rl_all = bool(self._rate_limited.all())
        self._rl_none = not bool(self._rate_limited.any())
        sb = np.broadcast_to(np.asarray(speed_bound, dtype=float), (B,)).copy()
        rb = np.broadcast_to(np.asarray(rate_bound, dtype=float), (B,)).copy()
        if not (np.all(sb > 0) and np.all(rb > 0)):
            raise PlantError(f"BatchVehicle: bounds must be positive, got {speed_bound!r}, {rate_bound!r}")
        self.speed_bound, self.rate_bound = sb, rb
        self._sb2 = float(sb[0] ** 2) if np.all(sb == sb[0]) else sb**2
        self._rb2 = float(rb[0] ** 2) if np.all(rb == rb[0]) else rb**2
        given = _per_body_rows(x0, B, 12, "x0")
        if given is None:
            xs = np.zeros((B, 12))
            for i, (p, c) in enumerate(zip(resolved, self.current, strict=True)):
                xs[i, 6] = p.trim_speed
                xs[i] = moving_with_water(xs[i], c)
            given = xs
        self.x0 = given
        u0a = _per_body_rows(np.zeros(2) if u0 is None else u0, B, 2, "u0")
        assert u0a is not None
        if np.any(np.abs(u0a) > self.fin_max[:, None]):
            raise PlantError("BatchVehicle: u0 must lie within each body's fin travel ±fin_max")
        self.u0 = u0a

    def _build_mujoco(self, xml: str | Path | None, spacing: float) -> tuple[mujoco.MjModel, mujoco.MjData]:
        """The MuJoCo model of the B free bodies and the views of its data this class reads and writes."""
        B, h, resolved = self.B, self.physics_dt, self.params
        m = _build_model(B, xml, float(spacing))
        m.opt.timestep = h
        m.opt.gravity[:] = 0.0
        if m.nv != 6 * B or m.nbody != B + 1 or m.njnt != B or np.any(m.jnt_type != mujoco.mjtJoint.mjJNT_FREE):
            raise PlantError(f"BatchVehicle: expected {B} free bodies, got nbody = {m.nbody}, nv = {m.nv}")
        for i, p in enumerate(resolved):
            apply_params(m, p, body=f"{BODY}_{i}")
        self.mj_model = m
        self.mj_data = d = mujoco.MjData(m)
        self._qpos = d.qpos.reshape(B, 7)
        self._qvel = d.qvel.reshape(B, 6)
        self._bias = d.qfrc_bias.reshape(B, 6)
        self._qfrc = d.qfrc_applied.reshape(B, 6)
        self._xmat = d.xmat.reshape(B + 1, 9)[1:]
        self._off = m.qpos0.reshape(B, 7)[:, :3].copy()  # each body's grid offset (MJCF world)
        return m, d

    def _set_forces(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        """The force model's coefficients and the added-mass algebra: the single vehicle's code on (B,) arrays."""
        B, resolved = self.B, self.params
        models = {id(p): hydro_model(p) for p in resolved}
        hm = [models[id(p)] for p in resolved]
        self._hydro_fn = hm[0].wrench
        self._hc = type(hm[0]).stack(hm)
        # M_b of each body from MuJoCo at the identity pose at the origin (HydroApplier's), checked against M_RB
        d.qpos[:] = np.tile([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0], B)
        mujoco.mj_forward(m, d)
        cols = np.zeros((6, 6 * B))
        e = np.zeros(6 * B)
        for j in range(6):
            e[:] = 0.0
            e[j::6] = 1.0
            mujoco.mj_mulM(m, d, cols[j], e)
        Mblk = cols.reshape(6, B, 6).transpose(1, 2, 0)  # [i, row, col]
        kinv_rows, ma_rows, mac_rows = [], [], []
        per: dict[int, tuple] = {}
        for i, p in enumerate(resolved):
            R = self._xmat[i].reshape(3, 3)
            J = np.zeros((6, 6))
            J[:3, :3] = R.T
            J[3:, 3:] = np.eye(3)
            M_b = J @ Mblk[i] @ J.T
            mod = hm[i]
            M_rb = _T6[:, None] * mod.rigid_body_mass_matrix() * _T6[None, :]
            err = np.max(np.abs(M_b - M_rb))
            if err > 1e-8 * max(1.0, np.max(np.abs(M_rb))):
                raise PlantError(f"BatchVehicle: body {i}'s MJCF mass matrix differs from its M_RB by {err:.3g}")
            pkey = id(p)
            if pkey not in per:
                ma_fsd = mod.added_mass_matrix()
                MA = _T6[:, None] * ma_fsd * _T6[None, :]
                per[pkey] = (
                    MA,
                    added_mass_entries(MA, "BatchVehicle"),
                    [float(ma_fsd[a, b]) for a, b in ((0, 0), (1, 1), (2, 2), (4, 2), (5, 1))],
                )
            MA, ma_e, mac = per[pkey]
            kinv_rows.append(np.linalg.inv(M_b + MA).reshape(-1))
            ma_rows.append(ma_e)
            mac_rows.append(mac)
        self._kernel_fn = added_mass_algebra(stack_coefficients(kinv_rows), stack_coefficients(ma_rows))
        self._mac = stack_coefficients(mac_rows)

    def _allocate(self) -> None:
        """The per-step buffers and the per-body stop records."""
        B = self.B
        self._R = np.empty((9, B))
        self._V = np.empty((6, B))
        self._Bs = np.empty((6, B))
        self._out = np.empty((6, B))
        self._nd = np.empty((6, B))
        self._sq = np.empty((B, 6))
        self._qpos_prev = np.empty((B, 7))
        self._f = np.zeros((2, B))  # fin angles (δr, δs) per body
        self._k = np.zeros(B, dtype=np.int64)  # physics steps since each body's reset
        self._frozen = np.zeros(0, dtype=np.intp)
        self.diverged = np.zeros(B, dtype=bool)
        self.stop_reason: list[str | None] = [None] * B
        self.stop_message: list[str | None] = [None] * B
        self.stop_detail: list[str | None] = [None] * B
        self.stop_time = np.full(B, np.nan)
        self.applied_input = np.zeros((B, 2))
        self._psi_prev = np.zeros(B)
        self._psi_turns = np.zeros(B)

    # ------------------------------------------------------------------------------------------
    @classmethod
    def from_vehicles(cls, vehicles: Sequence[Any], *, spacing: float = 2.0) -> BatchVehicle:
        """The batch of these :class:`~auvsim.remus.vehicle.RemusVehicle` (or mission plants): each body with its
        vehicle's simulated parameters, current, ``x0``, reset fins ``u0``, rate limit and bounds.

        Raises
        ------
        PlantError
            When the vehicles differ in ``physics_dt``, ``hydrodynamics``, ``outputs`` or MJCF file.
        """
        vs = list(vehicles)
        if not vs:
            raise PlantError("BatchVehicle.from_vehicles: no vehicles")
        v0 = vs[0]
        for what in ("physics_dt", "hydrodynamics", "outputs", "_xml"):
            vals = {repr(getattr(v, what)) for v in vs}
            if len(vals) > 1:
                raise PlantError(f"BatchVehicle.from_vehicles: the vehicles differ in {what.lstrip('_')}: {vals}")
        return cls(
            len(vs),
            [v.params for v in vs],
            physics_dt=v0.physics_dt,
            rate_limit=[bool(v.rate_limit) for v in vs],
            x0=np.array([v.x0 for v in vs]),
            current=[v.current for v in vs],
            hydrodynamics=v0.hydrodynamics,
            outputs=v0.outputs,
            xml=v0._xml,
            u0=np.array([np.asarray(v.u0, dtype=float) for v in vs]),
            speed_bound=np.array([v.speed_bound for v in vs]),
            rate_bound=np.array([v.rate_bound for v in vs]),
            spacing=spacing,
        )

    # ------------------------------------------------------------------------------------------
    @property
    def input_range(self) -> tuple[tuple[Any, Any], tuple[Any, Any]]:
        """The fin travel, ((lo, hi) for δr, (lo, hi) for δs), rad: ±``fin_max`` (floats when every body has the
        same travel, else (B,) arrays)."""
        fm = self.fin_max
        f: Any = float(fm[0]) if np.all(fm == fm[0]) else fm.copy()
        return ((-f, f), (-f, f))

    @property
    def fins(self) -> np.ndarray:
        """The actual fin angles (δr, δs) after the rate limiter, rad, shape (B, 2)."""
        return self._f.T.copy()

    @property
    def time(self) -> np.ndarray:
        """Simulated time of each body since its reset, s, shape (B,)."""
        return self._k * self.physics_dt

    @property
    def state(self) -> np.ndarray:
        """NED states [x y z φ θ ψ u v w p q r], shape (B, 12), ψ continuous (unwrapped per body)."""
        B = self.B
        x = np.empty((B, 12))
        qp, qv, R = self._qpos, self._qvel, self._xmat
        off = self._off
        x[:, 0] = qp[:, 0] - off[:, 0]
        x[:, 1] = -(qp[:, 1] - off[:, 1])
        x[:, 2] = -(qp[:, 2] - off[:, 2])
        # R_NED = T R T: (2,1) → R21, (2,2) → R22, (2,0) → −R20, (1,0) → −R10, (0,0) → R00
        x[:, 3] = np.arctan2(R[:, 7], R[:, 8])
        x[:, 4] = -np.arcsin(np.clip(-R[:, 6], -1.0, 1.0))
        psi = np.arctan2(-R[:, 3], R[:, 0]) + self._psi_turns
        k = np.round((self._psi_prev - psi) / (2 * math.pi))
        self._psi_turns += 2 * math.pi * k
        psi += 2 * math.pi * k
        self._psi_prev[:] = psi
        x[:, 5] = psi
        vx, vy, vz = qv[:, 0], qv[:, 1], qv[:, 2]
        x[:, 6] = R[:, 0] * vx + R[:, 3] * vy + R[:, 6] * vz
        x[:, 7] = -(R[:, 1] * vx + R[:, 4] * vy + R[:, 7] * vz)
        x[:, 8] = -(R[:, 2] * vx + R[:, 5] * vy + R[:, 8] * vz)
        x[:, 9] = qv[:, 3]
        x[:, 10] = -qv[:, 4]
        x[:, 11] = -qv[:, 5]
        return x

    def output(self) -> np.ndarray:
        """The selected state entries, shape (B, q)."""
        return self.state[:, self._out_idx]

    def forces(self) -> np.ndarray:
        """``qfrc_applied`` of each body's free joint after the last physics step, shape (B, 6) (a copy):
        [R g_lin; g_ang] of the module docstring, N and N·m in MuJoCo's joint coordinates."""
        return self._qfrc.copy()

    def _setup_currents(self) -> None:
        """Constant means into (3, B), varying currents sampled in blocks (from :attr:`current`)."""
        B = self.B
        self._has_current = any(c is not None for c in self.current)
        self._c0 = np.zeros((3, B))
        self._c1 = np.zeros((3, B))
        var = [i for i, c in enumerate(self.current) if c is not None and not c.constant]
        for i, c in enumerate(self.current):
            if c is not None:
                self._c0[:, i] = c.mean
        self._c1[:] = self._c0
        self._var_idx = np.array(var, dtype=np.intp)
        self._var_cur: list[OceanCurrent] = [c for c in self.current if c is not None and not c.constant]
        self._cbuf = np.zeros((len(var), _CUR_BLOCK + 1, 3))
        self._cbase = np.full(len(var), -(_CUR_BLOCK + 1), dtype=np.int64)
        self._var_ar = np.arange(len(var))
        self._currents_stale = False

    def set_current(self, index: int, current: Any) -> None:
        """Body ``index`` in ``current`` (as ``RemusVehicle``'s ``current``: an OceanCurrent, 3 floats, a mapping;
        None: still water) from its next physics step on. A varying current's sample index is the body's own
        physics-step count since its last :meth:`reset` (so a reset replays it from its start)."""
        i = int(index)
        if not 0 <= i < self.B:
            raise PlantError(f"BatchVehicle.set_current: body index {index!r} outside 0 … {self.B - 1}")
        h = self.physics_dt
        c = make_current(current, h)
        if c is not None and not c.constant and c.dt != h:
            c = c.with_dt(h)
        self.current[i] = c
        # rebuilt once before the next reset or physics step: a vector env's autoreset sets the currents of all B
        # bodies one by one, and rebuilding the (B,) tables at each call cost O(B²) (0.5 s for B = 1,000)
        self._currents_stale = True

    def _warnings(self) -> int:
        return int(self.mj_data.warning.number.sum())

    # ------------------------------------------------------------------------------------------
    def reset(
        self,
        x0: Sequence[float] | np.ndarray | None = None,
        mask: Sequence[bool] | np.ndarray | None = None,
        u0: Sequence[float] | np.ndarray | None = None,
    ) -> np.ndarray:
        """Back to ``x0`` (or the given states) with the fins at ``u0`` (neutral by default); returns y, (B, q).

        Parameters
        ----------
        x0 : array_like, shape (12,) or (B, 12), optional
            New initial states (kept as :attr:`x0` of the reset bodies); default: the stored ones.
        mask : array_like of bool, shape (B,), optional
            Reset only these bodies (default all); the others are not touched.
        u0 : array_like, shape (2,) or (B, 2), optional
            Fins (δr, δs) of the reset bodies, rad, kept as their :attr:`u0` (the rate limiter slews from them);
            default: the stored ones.
        """
        B = self.B
        if self._currents_stale:
            self._setup_currents()
        if mask is None:
            idx = np.arange(B)
        else:
            mk = np.asarray(mask, dtype=bool).reshape(-1)
            if mk.shape != (B,):
                raise PlantError(f"BatchVehicle.reset: mask must have shape ({B},), got {mk.shape}")
            idx = np.flatnonzero(mk)
        if x0 is not None:
            new = _per_body_rows(x0, B, 12, "reset x0")
            assert new is not None
            self.x0[idx] = new[idx]
        if u0 is not None:
            fins = _per_body_rows(u0, B, 2, "reset u0")
            assert fins is not None
            if not np.all(np.isfinite(fins)):
                raise PlantError("BatchVehicle.reset: u0 must be finite fin angles (rad)")
            self.u0[idx] = fins[idx]
        qp, qv = self._qpos, self._qvel
        quat = np.zeros(4)
        for i in idx.tolist():
            x = self.x0[i]
            Rn = rotation_ned(x[3], x[4], x[5])
            R = Rn * _T6[:3, None] * _T6[None, :3]
            mujoco.mju_mat2Quat(quat, R.reshape(-1))
            o = self._off[i]
            qp[i, 0], qp[i, 1], qp[i, 2] = x[0] + o[0], -x[1] + o[1], -x[2] + o[2]
            qp[i, 3:] = quat
            qv[i, :3] = R @ np.array([x[6], -x[7], -x[8]])
            qv[i, 3:] = (x[9], -x[10], -x[11])
            self._psi_prev[i] = x[5]
            self._psi_turns[i] = x[5] - math.atan2(math.sin(x[5]), math.cos(x[5]))
        self._qfrc[idx] = 0.0
        self._f[:, idx] = self.u0[idx].T
        self.applied_input[idx] = self.u0[idx]
        self._k[idx] = 0
        self.diverged[idx] = False
        for i in idx.tolist():
            self.stop_reason[i] = self.stop_message[i] = self.stop_detail[i] = None
        self.stop_time[idx] = np.nan
        if mask is None:
            self.mj_data.time = 0.0
        self._cbase[np.isin(self._var_idx, idx)] = -(_CUR_BLOCK + 1)
        # a reset state outside the bounds is diverged at once (t = 0)
        v = qv[idx]
        s2 = v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2]
        w2 = v[:, 3] * v[:, 3] + v[:, 4] * v[:, 4] + v[:, 5] * v[:, 5]
        sb2 = self._sb2 if isinstance(self._sb2, float) else self._sb2[idx]
        rb2 = self._rb2 if isinstance(self._rb2, float) else self._rb2[idx]
        out = ~((s2 < sb2) & (w2 < rb2))
        self._frozen = np.flatnonzero(self.diverged)
        if np.any(out):
            self._diverge(idx[out], s2[out], w2[out], None)
        mujoco.mj_kinematics(self.mj_model, self.mj_data)
        self._warn0 = self._warnings()
        return self.output()

    # ------------------------------------------------------------------------------------------
    def _diverge(self, ids: np.ndarray, s2: np.ndarray, w2: np.ndarray, qpos_before: np.ndarray | None) -> None:
        """Mark and freeze bodies ``ids`` that failed the bounds test (RemusVehicle._check's order of reasons)."""
        t_of = self._k * self.physics_dt
        for n, i in enumerate(ids.tolist()):
            if self.diverged[i]:
                continue
            a, b = float(s2[n]), float(w2[n])
            sb, rb = self.speed_bound[i], self.rate_bound[i]
            finite_q = bool(np.all(np.isfinite(self._qpos[i])))
            if not (math.isfinite(a) and math.isfinite(b)) or not finite_q:
                why = ("state", "NaN or inf in the state")
            elif a > sb * sb:
                why = ("speed", f"speed |v| = {math.sqrt(a):.4g} m/s > bound {sb:g} m/s")
            elif b > rb * rb:
                why = ("angular_rate", f"angular rate |ω| = {math.sqrt(b):.4g} rad/s > bound {rb:g} rad/s")
            else:
                continue  # exactly on a bound: RemusVehicle runs on too
            self._freeze(i, why, float(t_of[i]), qpos_before)

    def _freeze(self, i: int, why: tuple[str, str], t: float, qpos_before: np.ndarray | None) -> None:
        self.diverged[i] = True
        self.stop_reason[i] = why[0]
        self.stop_message[i] = diverged_message(f"body {i}", t, why[1])
        self.stop_detail[i] = why[1]
        self.stop_time[i] = t
        if qpos_before is not None and not np.all(np.isfinite(self._qpos[i])):
            self._qpos[i] = qpos_before[i]
        self._qvel[i] = 0.0
        self._qfrc[i] = 0.0
        self._frozen = np.flatnonzero(self.diverged)

    # ------------------------------------------------------------------------------------------
    def _currents(self) -> tuple[np.ndarray, np.ndarray]:
        """The current at the start and the end of this physics step per body, (3, B) each, NED m/s."""
        if len(self._var_idx):
            kk = self._k[self._var_idx]
            j = kk - self._cbase
            need = np.flatnonzero(j + 1 > _CUR_BLOCK)
            blocks: dict[tuple[int, int], np.ndarray] = {}  # bodies sharing a current object share its samples
            for r in need.tolist():
                cur = self._var_cur[r]
                base = int(kk[r])
                key = (id(cur), base)
                if key not in blocks:
                    blocks[key] = cur.window(base, _CUR_BLOCK + 1)
                self._cbuf[r] = blocks[key]
                self._cbase[r] = base
            j = kk - self._cbase
            self._c0[:, self._var_idx] = self._cbuf[self._var_ar, j].T
            self._c1[:, self._var_idx] = self._cbuf[self._var_ar, j + 1].T
        return self._c0, self._c1

    def _apply(self) -> None:
        """Hydro forces plus the implicit added mass of every body into ``qfrc_applied`` (after mj_step1)."""
        np.copyto(self._R, self._xmat.T)
        np.copyto(self._V, self._qvel.T)
        np.copyto(self._Bs, self._bias.T)
        R00, R01, R02, R10, R11, R12, R20, R21, R22 = self._R
        vx, vy, vz, wx, wy, wz = self._V
        dr, ds = self._f
        bx = R00 * vx + R10 * vy + R20 * vz
        by = R01 * vx + R11 * vy + R21 * vz
        bz = R02 * vx + R12 * vy + R22 * vz
        if not self._has_current:
            f = self._hydro_fn(self._hc, ARRAY, bx, -by, -bz, wx, -wy, -wz, -R20, R21, R22, dr, ds)
        else:
            c0, c1 = self._currents()
            varying = c1 if len(self._var_idx) else None
            b, om, fins = (bx, by, bz), (wx, wy, wz), (dr, ds)
            f = wrench_in_current(
                self._hydro_fn, self._hc, ARRAY, self._R, b, om, fins, self._mac, c0, varying, self.physics_dt
            )
        out = self._out
        out[0], out[1], out[2], out[3], out[4], out[5] = self._kernel_fn(
            *self._R, bx, by, bz, wx, wy, wz, f, self._Bs, self._nd
        )
        if not float(np.abs(self._nd).max()) < ACC_GUARD:  # also NaN
            self._guard_acceleration()
        if len(self._frozen):
            out[:, self._frozen] = 0.0
        np.copyto(self._qfrc, out.T)

    def _guard_acceleration(self) -> None:
        """Freeze the bodies whose acceleration MuJoCo would refuse (before mj_step2; the module docstring)."""
        peak = np.abs(self._nd).max(axis=0)
        bad = np.flatnonzero(~(peak < ACC_GUARD) & ~self.diverged)
        t_of = self._k * self.physics_dt
        for i in bad.tolist():
            self._freeze(
                i,
                ("acceleration", f"added-mass acceleration {peak[i]:.4g} beyond {ACC_GUARD:g} (MuJoCo's limit)"),
                float(t_of[i]),
                None,
            )
            self._out[:, i] = 0.0

    def _post_step(self) -> None:
        """The bounds test of every body after a physics step (RemusVehicle.step's), freezing the ones outside."""
        sq = np.multiply(self._qvel, self._qvel, out=self._sq)
        s2 = sq[:, 0] + sq[:, 1] + sq[:, 2]
        w2 = sq[:, 3] + sq[:, 4] + sq[:, 5]
        ok = (s2 < self._sb2) & (w2 < self._rb2)
        if not ok.all():
            bad = np.flatnonzero(~ok & ~self.diverged)
            if len(bad):
                self._diverge(bad, s2[bad], w2[bad], self._qpos_prev)
        if len(self._frozen):
            fz = self._frozen
            self._qvel[fz] = 0.0
            fin = np.all(np.isfinite(self._qpos[fz]), axis=1)
            if not fin.all():
                self._qpos[fz[~fin]] = self._qpos_prev[fz[~fin]]

    def _physics_step(self, cmd: np.ndarray) -> None:
        """One physics step of every body with fin commands ``cmd`` (2, B), rad, already clipped."""
        if self._currents_stale:
            self._setup_currents()
        f = self._f
        if self._rl_all:
            dlt = cmd - f
            np.clip(dlt, -self._lim, self._lim, out=dlt)
            f += dlt
        elif self._rl_none:
            f[:] = cmd
        else:
            dlt = cmd - f
            np.clip(dlt, -self._lim, self._lim, out=dlt)
            np.copyto(f, np.where(self._rate_limited, f + dlt, cmd))
        m, d = self.mj_model, self.mj_data
        np.copyto(self._qpos_prev, self._qpos)
        mujoco.mj_step1(m, d)
        self._apply()
        mujoco.mj_step2(m, d)
        self._k += 1
        self._post_step()

    def physics_step(self, cmd: np.ndarray) -> None:
        """One MuJoCo step of every body with fin commands ``cmd`` (B, 2), rad, already clipped: rate limit,
        ``mj_step1``, vectorised hydro and added mass, ``mj_step2``, the bounds test."""
        c = np.asarray(cmd, dtype=float)
        if c.shape != (self.B, 2):
            raise PlantError(f"BatchVehicle.physics_step: cmd must have shape ({self.B}, 2), got {c.shape}")
        self._physics_step(np.ascontiguousarray(c.T))

    def _substeps(self, dt: float) -> int:
        return physics_substeps("BatchVehicle", dt, self.physics_dt)

    def step(self, u: np.ndarray, dt: float) -> np.ndarray:
        """Hold fin commands ``u`` (B, 2), rad, for ``dt`` s (an integer multiple of ``physics_dt``).

        Each row is clipped to ±``fin_max`` of its body (that is :attr:`applied_input`); a row with a NaN or inf
        freezes its body (``stop_reason`` ``"input"``) instead of raising.

        Returns
        -------
        ndarray, shape (B, q)
            The selected outputs at the end of the step.

        Raises
        ------
        PlantError
            Bad shape of ``u``, or ``dt`` not a positive multiple of the physics step.
        SimulationError
            When MuJoCo warned all the same (it has then reset the whole data): a bug, not a divergence.
        """
        B = self.B
        ua = np.asarray(u, dtype=float)
        if ua.shape != (B, 2):
            raise PlantError(f"BatchVehicle.step: u must have shape ({B}, 2), got {ua.shape}")
        if not 0 < dt < np.inf:
            raise PlantError(f"BatchVehicle.step: time step must be positive and finite, got {dt!r}")
        n = self._substeps(float(dt))
        fm = self.fin_max[:, None]
        cmd = np.clip(ua, -fm, fm)
        if not np.isfinite(cmd).all():
            rows = ~np.all(np.isfinite(cmd), axis=1)
            t_of = self._k * self.physics_dt
            for i in np.flatnonzero(rows & ~self.diverged).tolist():
                self._freeze(i, ("input", f"non-finite fin command {ua[i].tolist()}"), float(t_of[i]), None)
            cmd[rows] = self.applied_input[rows]
        self.applied_input = cmd
        cT = np.ascontiguousarray(cmd.T)
        for _ in range(n):
            self._physics_step(cT)
        if self._warnings() != self._warn0:
            names = [mujoco.mjtWarning(i).name for i, k in enumerate(self.mj_data.warning.number) if k]
            raise SimulationError(
                f"BatchVehicle: MuJoCo warning {names}: MuJoCo has reset the data of all {B} bodies",
                time=float(self.mj_data.time),
                quantity="mujoco_warning",
            )
        # mj_step2 leaves xmat at the start of the last step: bring the kinematics to the new qpos (as RemusVehicle)
        mujoco.mj_kinematics(self.mj_model, self.mj_data)
        return self.output()
