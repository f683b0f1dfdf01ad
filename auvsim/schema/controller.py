"""``[controller]``: one model per design (a discriminated union on ``type``), ``[controller.options]``
included, and the ``[constraints]``/``[qp]`` keys each design reads."""

from __future__ import annotations

from typing import Annotated, Any, ClassVar, Literal

from pydantic import (
    Discriminator,
    Field,
    PlainValidator,
    StrictBool,
    Tag,
)

from auvsim.schema.base import (
    _NUM,
    MAX_INTERVAL_SAMPLES,
    MAX_SAMPLES,
    MAX_TAYLOR_INSTANTS,
    MAX_TAYLOR_ORDER,
    LaguerreN,
    NonNegReal,
    PosReal,
    PosReals,
    QWeight,
    Reals,
    RWeight,
    Section,
    _choices,
    _err,
    _factory_name,
    _free_table,
    _got,
    _int,
    _matrix,
    _Options,
    _real,
    _table,
    _vec,
)


class _Controller(Section):
    @classmethod
    def _unknown(cls, key: str, data: dict) -> str:
        valid = [f for f in cls.model_fields if f != "type"]
        return (
            f"{key!r} is not used by controller type {data.get('type', 'cmpc')!r} (unknown key); valid keys: "
            f"{', '.join(valid)}"
        )


# ------------------------------------------------------------------------------- [controller]
class _Laguerre(_Controller):
    """The Laguerre CMPC design keys (chapter 2)."""

    p: PosReals
    N: LaguerreN
    Tp: PosReal
    Q: QWeight = None
    R: RWeight = None
    alpha: NonNegReal = 0.0
    rbar: Annotated[Any, _choices("thesis", "horizon")] = "thesis"
    observer: Annotated[Any, _choices("poles", "kalman")] = "poles"
    observer_poles: Reals = None
    kalman_process_noise: Annotated[Any, PlainValidator(_matrix(_real(lo=0.0)))] = 1.0
    kalman_measurement_noise: Annotated[Any, PlainValidator(_matrix(_real(lo=0.0)))] = 1.0


class CMPCController(_Laguerre):
    """``type = "cmpc"`` (the default type)."""

    type: Literal["cmpc"] = "cmpc"


class IMPCController(_Laguerre):
    """``type = "impc"``: ``open_loop_interval`` defaults to ``simulation.dt`` (then IMPC is CMPC)."""

    type: Literal["impc"]
    open_loop_interval: PosReal = None
    predicted_steps: Annotated[Any, PlainValidator(_int(1, MAX_INTERVAL_SAMPLES))] = None


FL_CONSTRAINT_METHODS = ("linear_qp", "nonlinear_slsqp", "nonlinear_shor")
FL_POLICIES = ("hold", "saturate", "raise")


def _theta(allowed: tuple[str, ...]) -> PlainValidator:
    def check(v: Any) -> Any:
        if isinstance(v, str) and not _NUM.match(v):
            if v not in allowed:
                raise _err(
                    "choice", f"expected {' or '.join(repr(a) for a in allowed)} or nominal value(s), got {_got(v)}"
                )
            return v
        return _vec(_real())(v)

    return PlainValidator(check)


class FLOptions(_Options):
    """``[controller.options]`` of ``nmpcfl``."""

    _design: ClassVar[str] = "nmpcfl"
    constraint_method: Annotated[Any, _choices(*FL_CONSTRAINT_METHODS)] = "linear_qp"
    solve_every: Annotated[Any, PlainValidator(_int(1, MAX_SAMPLES))] = 1
    policy: Annotated[Any, _choices(*FL_POLICIES)] = "saturate"
    zdot: Annotated[Any, _choices("difference", "model")] = "difference"
    theta: Annotated[Any, _theta(("plant", "zero"))] = "plant"
    design_model: Annotated[Any, _choices("exact", "approximate")] = "exact"
    cond_max: Annotated[Any, PlainValidator(_real(lo=1.0, lo_strict=True))] = None
    sigma_min: NonNegReal = None
    damping: PosReal = None
    optimizer: Annotated[Any, PlainValidator(_table)] = Field(default_factory=dict)


class TaylorOptions(_Options):
    """``[controller.options]`` of ``nmpctaylor``; ``tau`` defaults to ``simulation.dt``."""

    _design: ClassVar[str] = "nmpctaylor"
    order: Annotated[Any, PlainValidator(_int(1, MAX_TAYLOR_ORDER))] = 6
    Np: Annotated[Any, PlainValidator(_int(1, MAX_TAYLOR_INSTANTS))] = 6
    tau: PosReal = None
    relinearize: Annotated[Any, PlainValidator(_int(0, MAX_SAMPLES))] = 2
    theta: Annotated[Any, _theta(("zero",))] = None


class FLController(_Controller):
    """``type = "nmpcfl"``: feedback linearisation + Laguerre CMPC on the Brunovsky model (§5.2)."""

    type: Literal["nmpcfl"]
    p: PosReals
    N: LaguerreN
    Tp: PosReal
    Q: QWeight = None
    R: RWeight = 1e-4
    alpha: NonNegReal = 0.0
    options: FLOptions = Field(default_factory=FLOptions)


class TaylorController(_Controller):
    """``type = "nmpctaylor"``: Taylor-series prediction NMPC (§5.4)."""

    type: Literal["nmpctaylor"]
    Q: QWeight = None
    R: RWeight = None
    options: TaylorOptions = Field(default_factory=TaylorOptions)


class PythonController(_Controller):
    """``type = "python"``: a controller built by user code (the scenario executes it).

    ``factory(model, **options)`` is called with the plant's design model (``plant.model()``, None
    when the plant has none) and the ``[controller.options]`` table, plus ``dt`` (s), ``limits`` (the
    ``[constraints]`` limits, one list per key) and ``plant`` when its signature names them.
    ``state_feedback = true`` passes the plant state to ``step`` (``Measurement.x``).
    """

    type: Literal["python"]
    factory: Annotated[Any, PlainValidator(_factory_name)]
    options: Annotated[Any, PlainValidator(_free_table)] = Field(default_factory=dict)
    state_feedback: StrictBool = False


class AutopilotController(_Controller):
    """``type = "autopilot"``: one of the vehicle's autopilots (:mod:`auvsim.autopilot`), flown as the environments and
    benches fly it, on a REMUS vehicle plant (``remus`` or ``remus_mission``).

    ``agent`` names it (:func:`auvsim.autopilot.make_agent`: ``pid``, ``pid30``, ``mpc``, ``impc``, ``nmpc``) and
    ``task`` the dm_control task whose tuning it uses (``depth``, ``depth_current``: the target is the set-point of
    the plant's ``z`` output; ``heading``: of its ``psi``). The agent reads the plant state (its observation: depth,
    pitch, heading, body velocities, fins, target) and sets the fin angles itself, within its own fin limits.
    """

    type: Literal["autopilot"]
    agent: Literal["pid", "pid30", "mpc", "impc", "nmpc"]
    task: Literal["depth", "depth_current", "heading"] = "depth"


def _controller_tag(v: Any) -> str | None:
    if isinstance(v, dict):
        return v.get("type", "cmpc") if isinstance(v.get("type", "cmpc"), str) else None
    return getattr(v, "type", None)


CONTROLLER_MODELS: dict[str, type[_Controller]] = {
    "cmpc": CMPCController,
    "impc": IMPCController,
    "nmpcfl": FLController,
    "nmpctaylor": TaylorController,
    "python": PythonController,
    "autopilot": AutopilotController,
}
ControllerSection = Annotated[
    Annotated[CMPCController, Tag("cmpc")]
    | Annotated[IMPCController, Tag("impc")]
    | Annotated[FLController, Tag("nmpcfl")]
    | Annotated[TaylorController, Tag("nmpctaylor")]
    | Annotated[PythonController, Tag("python")]
    | Annotated[AutopilotController, Tag("autopilot")],
    Discriminator(_controller_tag),
]

#: the [constraints] and [qp] keys each design reads (everything else is an error for it)
CONSTRAINT_KEYS_READ = {
    "nmpcfl": {"u_min", "u_max"},
    "nmpctaylor": {"u_min", "u_max", "y_min", "y_max"},
    # a user controller gets the limits (its factory's ``limits``) and is checked against them; no QP keys
    "python": {"udot_min", "udot_max", "u_min", "u_max", "y_min", "y_max"},
    # an autopilot holds its own fin travel and rate (the vehicle's), as in the environments
    "autopilot": set(),
}
#: designs that never read the measured outputs (so a sensor could change nothing)
SENSORLESS = {
    "autopilot": "controller type 'autopilot' reads the vehicle state (its observation) and never the measured "
    "outputs, so a sensor would change nothing; remove [sensors] (sensors act on the outputs y only)",
    "nmpctaylor": "controller type 'nmpctaylor' reads the plant state (Measurement.x) and never the measured "
    "outputs, so a sensor would change nothing; remove [sensors] (sensors act on the outputs y only)",
}
QP_KEYS_READ = {"nmpcfl": {"method"}, "nmpctaylor": {"method"}, "python": set(), "autopilot": set()}
