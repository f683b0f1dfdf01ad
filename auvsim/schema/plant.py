"""``[plant]``: one model per plant (a discriminated union on ``name``), each declaring its own options."""

from __future__ import annotations

from typing import Annotated, Any, Literal, get_args

from pydantic import (
    Discriminator,
    Field,
    PlainValidator,
    Tag,
    model_validator,
)
from pydantic_core import PydanticCustomError

from auvsim.schema.base import (
    OptBool,
    OptStr,
    PosReal,
    Section,
    Signal,
    _choices,
    _dataclass_fields,
    _err,
    _factory_name,
    _free_table,
    _got,
    _param_table,
    _real,
    _strings,
    _vec,
)

_REMUS_PARAMS = _param_table("auvsim.remus.params:RemusParams", "RemusParams")
_FOSSEN_PARAMS = _param_table("auvsim.remus.fossen:FossenParams", "FossenParams")


def _vehicle_params(v: Any) -> dict:
    """``[plant] params`` of the MuJoCo vehicles: RemusParams or (``hydrodynamics = "fossen"``) FossenParams names;
    which of the two is checked by :meth:`_RemusHydro._model_keys` once ``hydrodynamics`` is known."""
    if isinstance(v, dict) and any(k not in _dataclass_fields("auvsim.remus.params:RemusParams") for k in v):
        try:
            return _FOSSEN_PARAMS.func(v)  # type: ignore[call-arg]
        except PydanticCustomError:
            pass
    return _REMUS_PARAMS.func(v)  # type: ignore[call-arg]


_TANK_PARAMS = _param_table("auvsim.plants.tanks:TankParams", "TankParams")
_THESIS_COEFFS = _param_table("auvsim.remus.linear:ThesisCoefficients", "ThesisCoefficients")


def _hydro_scale(v: Any) -> dict:
    """``[plant] hydro_scale``: {group = factor > 0, buoyancy_offset = N} (:func:`auvsim.remus.params.scale_hydro`)."""
    from auvsim.remus.params import HYDRO_SCALE_KEYS

    if not isinstance(v, dict):
        raise _err("table", f"expected a table {{group = factor}} of {', '.join(HYDRO_SCALE_KEYS)}, got {_got(v)}")
    out = {}
    for k, x in v.items():
        path = f"plant.hydro_scale.{k}"
        if k not in HYDRO_SCALE_KEYS:
            msg = f"unknown coefficient group {k!r}; valid: {', '.join(HYDRO_SCALE_KEYS)}"
            raise PydanticCustomError("not_read", "{msg}", {"path": path, "msg": msg})
        try:
            out[k] = _real()(x) if k == "buoyancy_offset" else _real(lo=0.0, lo_strict=True)(x)
        except PydanticCustomError as exc:
            what = " (N, added to the buoyancy)" if k == "buoyancy_offset" else " (a factor)"
            raise PydanticCustomError("not_read", "{msg}", {"path": path, "msg": exc.message() + what}) from None
    return out


_HYDRO_SCALE = PlainValidator(_hydro_scale)

VEHICLE_OUTPUTS = ("x", "y", "z", "phi", "theta", "psi", "u", "v", "w", "p", "q", "r")
LINEAR_REMUS_OUTPUTS = ("q", "r", "y", "z", "psi", "theta")


def _outputs(allowed: tuple[str, ...]) -> PlainValidator:
    def check(v: Any) -> list[str]:
        names = _strings(v)
        bad = [n for n in names if n not in allowed]
        if bad:
            raise _err("choice", f"expected outputs among {', '.join(allowed)}, got {bad}")
        return names

    return PlainValidator(check)


class _Plant(Section):
    name: str

    @classmethod
    def _unknown(cls, key: str, data: dict) -> str:
        valid = [f for f in cls.model_fields if f != "name"]
        return f"plant {data.get('name')!r} takes no option {key!r}; it takes: {', '.join(valid) or 'none'}"


class NoOptions(_Plant):
    """extruder, extruder_siso, copolymer: no options."""

    name: Literal["extruder", "extruder_siso", "copolymer"]


class TanksPlant(_Plant):
    """The nonlinear coupled tanks (levels in % of 50 cm, inflows in L/s)."""

    name: Literal["tanks"]
    levels0: Annotated[Any, PlainValidator(_vec(_real(lo=0.0, hi=100.0), allow_scalar=False, length=2))] = None
    u0: Annotated[Any, PlainValidator(_vec(_real(lo=0.0), allow_scalar=False, length=2))] = None
    design_level: Annotated[Any, PlainValidator(_real(lo=0.0, hi=100.0, lo_strict=True))] = None
    linearization: Annotated[Any, _choices("thesis", "operating_point")] = None
    targets: Annotated[Any, PlainValidator(_vec(_real(lo=0.0, hi=100.0), allow_scalar=False, length=2))] = None
    params: Annotated[Any, _TANK_PARAMS] = None
    max_substep: PosReal = None


class TanksLinearPlant(_Plant):
    name: Literal["tanks_linear"]
    design_level: Annotated[Any, PlainValidator(_real(lo=0.0, hi=100.0, lo_strict=True))] = None
    linearization: Annotated[Any, _choices("thesis", "operating_point")] = None
    targets: Annotated[Any, PlainValidator(_vec(_real(lo=0.0, hi=100.0), allow_scalar=False, length=2))] = None


class SymbolicPlantOptions(_Plant):
    name: Literal["mimo515", "mimo517", "ballbeam_thesis"]
    x0: Signal = None


class BallBeamPlant(_Plant):
    name: Literal["ballbeam"]
    x0: Signal = None
    B: PosReal = None
    g: PosReal = None


class CSTRPlant(_Plant):
    name: Literal["cstr"]
    x0: Signal = None
    Cb1: PosReal = None
    Cb2: PosReal = None
    k1: PosReal = None
    k2: PosReal = None


class DiveTurnNonlinearPlant(_Plant):
    name: Literal["remus_diveturn_nonlinear"]
    x0: Signal = None
    U: PosReal = None


class RemusLinearPlant(_Plant):
    name: Literal["remus_linear"]
    coeffs: Annotated[Any, _THESIS_COEFFS] = None
    outputs: Annotated[Any, _outputs(LINEAR_REMUS_OUTPUTS)] = None
    x0: Signal = None


class _RemusHydro(_Plant):
    """``hydrodynamics = "prestero" | "fossen"`` of the MuJoCo vehicles: ``params`` names the chosen model's
    parameters, and ``hydro_scale`` (Prestero's coefficient groups) is refused on Fossen's model."""

    hydrodynamics: Annotated[Any, _choices("prestero", "fossen")] = None

    @model_validator(mode="after")
    def _model_keys(self) -> _RemusHydro:
        def bad(path: str, msg: str) -> PydanticCustomError:
            return PydanticCustomError("not_read", "{msg}", {"key": path, "path": path, "msg": msg})

        fossen = self.hydrodynamics == "fossen"
        if fossen and getattr(self, "hydro_scale", None):
            raise bad(
                "plant.hydro_scale",
                "hydro_scale scales Prestero's coefficient groups; it is not defined for plant.hydrodynamics = "
                "'fossen' (remove hydro_scale, or use hydrodynamics = 'prestero')",
            )
        params = getattr(self, "params", None) or {}
        cls = "auvsim.remus.fossen:FossenParams" if fossen else "auvsim.remus.params:RemusParams"
        fields = _dataclass_fields(cls)
        unknown = [k for k in params if k not in fields]
        if unknown:
            what = "FossenParams (plant.hydrodynamics = 'fossen')" if fossen else "RemusParams"
            raise bad("plant.params", f"unknown {what} parameter {unknown[0]!r}; valid: {', '.join(fields)}")
        return self


_VEHICLE_PARAMS = PlainValidator(_vehicle_params)


class RemusPlant(_RemusHydro):
    """The MuJoCo vehicle, fins neutral at the start. (``RemusVehicle``'s ``control_dt`` is not a scenario key:
    a scenario's control step is ``simulation.dt``.)"""

    name: Literal["remus"]
    params: Annotated[Any, _VEHICLE_PARAMS] = None
    physics_dt: PosReal = None
    outputs: Annotated[Any, _outputs(VEHICLE_OUTPUTS)] = None
    x0: Signal = None
    rate_limit: OptBool = None
    speed_bound: PosReal = None
    rate_bound: PosReal = None
    xml: OptStr = None
    hydro_scale: Annotated[Any, _HYDRO_SCALE] = None


class RemusMissionPlant(_RemusHydro):
    """The MuJoCo vehicle started in trim, designed on its own linearisation."""

    name: Literal["remus_mission"]
    params: Annotated[Any, _VEHICLE_PARAMS] = None
    outputs: Annotated[Any, _outputs(VEHICLE_OUTPUTS)] = None
    physics_dt: PosReal = None
    x0: Signal = None
    u0: Signal = None
    model: Annotated[Any, _choices("trim", "trim_full")] = None
    hydro_scale: Annotated[Any, _HYDRO_SCALE] = None


def _diveturn_outputs(v: Any) -> list[str]:
    """``["y", "z"]`` or ``["psi", "z"]``: the output pairs (6.16) is feedback-linearisable for."""
    names = _strings(v)
    if names not in (["y", "z"], ["psi", "z"]):
        raise _err("choice", f'expected ["y", "z"] or ["psi", "z"] (heading guidance), got {_got(v)}')
    return names


class RemusDiveTurnPlant(_Plant):
    name: Literal["remus_vehicle_diveturn"]
    params: Annotated[Any, _REMUS_PARAMS] = None
    physics_dt: PosReal = None
    x0: Signal = None
    U: PosReal = None
    model: Annotated[Any, _choices("body", "velocity")] = None
    outputs: Annotated[Any, PlainValidator(_diveturn_outputs)] = None


class PythonPlant(_Plant):
    """``name = "python"``: a plant built by user code, ``factory(**options)`` (the scenario executes it)."""

    name: Literal["python"]
    factory: Annotated[Any, PlainValidator(_factory_name)]
    options: Annotated[Any, PlainValidator(_free_table)] = Field(default_factory=dict)


PLANT_MODELS: tuple[type[_Plant], ...] = (
    NoOptions,
    TanksPlant,
    TanksLinearPlant,
    SymbolicPlantOptions,
    BallBeamPlant,
    CSTRPlant,
    DiveTurnNonlinearPlant,
    RemusLinearPlant,
    RemusPlant,
    RemusMissionPlant,
    RemusDiveTurnPlant,
    PythonPlant,
)


def _plant_tag(v: Any) -> str | None:
    return v.get("name") if isinstance(v, dict) else getattr(v, "name", None)


def _plant_names() -> dict[str, type[_Plant]]:
    out: dict[str, type[_Plant]] = {}
    for m in PLANT_MODELS:
        for n in get_args(m.model_fields["name"].annotation):
            out[n] = m
    return out


PLANT_BY_NAME = _plant_names()
#: the union's tag of each plant model (one tag per model; a plant name maps to its model's tag)
_TAGS: dict[str, type[_Plant]] = {get_args(m.model_fields["name"].annotation)[0]: m for m in PLANT_MODELS}
_NAME_TO_TAG = {n: next(t for t, mm in _TAGS.items() if mm is m) for n, m in PLANT_BY_NAME.items()}


def _plant_discriminator(v: Any) -> str | None:
    name = _plant_tag(v)
    if not isinstance(name, str):
        return None
    return _NAME_TO_TAG.get(name, name)  # an unknown name is an invalid tag (reported with the list)


PlantSection = Annotated[
    Annotated[NoOptions, Tag("extruder")]
    | Annotated[TanksPlant, Tag("tanks")]
    | Annotated[TanksLinearPlant, Tag("tanks_linear")]
    | Annotated[SymbolicPlantOptions, Tag("mimo515")]
    | Annotated[BallBeamPlant, Tag("ballbeam")]
    | Annotated[CSTRPlant, Tag("cstr")]
    | Annotated[DiveTurnNonlinearPlant, Tag("remus_diveturn_nonlinear")]
    | Annotated[RemusLinearPlant, Tag("remus_linear")]
    | Annotated[RemusPlant, Tag("remus")]
    | Annotated[RemusMissionPlant, Tag("remus_mission")]
    | Annotated[RemusDiveTurnPlant, Tag("remus_vehicle_diveturn")]
    | Annotated[PythonPlant, Tag("python")],
    Discriminator(_plant_discriminator),
]
