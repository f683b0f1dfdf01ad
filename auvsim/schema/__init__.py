"""The typed scenario schema: one pydantic model per section, every default in one place.

A scenario file is validated as a whole, once, by :func:`validate_model` before anything is built:
unknown keys are forbidden (the message lists the valid ones), ``[plant]`` is a discriminated
union on ``name`` (each plant declares its own options), ``[controller]`` one on ``type``
(each design declares the keys it reads, ``[controller.options]`` included), and the
cross-section rules (``r`` or ``setpoint``, never both; the constraint and QP keys a design
reads; the bounded number of samples) are checked at the top.

Numbers
-------
- ``Real``: an integer, a float or a fraction string (``"1/15"``); finite; never a boolean.
- ``Int``: an integer (``2.5`` and ``"3"`` are errors).
- Angles: on the keys whose values are per-channel signals (limits, set-points, disturbance
  magnitudes, initial states and inputs), a string may carry a unit: ``"15 deg"``, ``"0.2 rad"``
  for angles, ``"20 deg/s"``, ``"0.3 rad/s"`` for rates. The value is converted to radians
  (per second) and remembers its unit (:class:`Quantity`), so that the build step can check
  that the channel it lands on really is an angle (``[rad]``) or an angular rate (``[rad/s]``).
  Anywhere else a unit is an error (``N = "100 deg"``, ``duration = "30 deg"``).

Modules, one per section
------------------------
:mod:`~auvsim.schema.base` (number types, the section base class), :mod:`~auvsim.schema.plant`,
:mod:`~auvsim.schema.controller`, :mod:`~auvsim.schema.constraints`, :mod:`~auvsim.schema.qp`,
:mod:`~auvsim.schema.simulation` (set-points, disturbances, reference models), :mod:`~auvsim.schema.guidance`,
:mod:`~auvsim.schema.environment`, :mod:`~auvsim.schema.output`, :mod:`~auvsim.schema.sensors`,
:mod:`~auvsim.schema.scenario` (the whole scenario, the cross-section rules) and :mod:`~auvsim.schema.validation`
(:func:`validate_model`, :func:`check_key_value`, the error messages). Every name is re-exported here, so
``from auvsim.schema import X`` works as it did when the schema was one module.
"""

from auvsim.schema.base import _FACTORY as _FACTORY
from auvsim.schema.base import _INF as _INF
from auvsim.schema.base import _NUM as _NUM
from auvsim.schema.base import ANGLE_UNITS as ANGLE_UNITS
from auvsim.schema.base import MAX_INTERVAL_SAMPLES as MAX_INTERVAL_SAMPLES
from auvsim.schema.base import MAX_LAGUERRE_N as MAX_LAGUERRE_N
from auvsim.schema.base import MAX_SAMPLES as MAX_SAMPLES
from auvsim.schema.base import MAX_TAYLOR_INSTANTS as MAX_TAYLOR_INSTANTS
from auvsim.schema.base import MAX_TAYLOR_ORDER as MAX_TAYLOR_ORDER
from auvsim.schema.base import RATE_UNITS as RATE_UNITS
from auvsim.schema.base import WEIGHT_TOL as WEIGHT_TOL
from auvsim.schema.base import Int as Int
from auvsim.schema.base import LaguerreN as LaguerreN
from auvsim.schema.base import Limit as Limit
from auvsim.schema.base import Names as Names
from auvsim.schema.base import NonNegInt as NonNegInt
from auvsim.schema.base import NonNegReal as NonNegReal
from auvsim.schema.base import NonNegReals as NonNegReals
from auvsim.schema.base import OptBool as OptBool
from auvsim.schema.base import OptStr as OptStr
from auvsim.schema.base import PosInt as PosInt
from auvsim.schema.base import PosReal as PosReal
from auvsim.schema.base import PosReals as PosReals
from auvsim.schema.base import Quantity as Quantity
from auvsim.schema.base import QWeight as QWeight
from auvsim.schema.base import RateLimit as RateLimit
from auvsim.schema.base import Real as Real
from auvsim.schema.base import Reals as Reals
from auvsim.schema.base import RWeight as RWeight
from auvsim.schema.base import Section as Section
from auvsim.schema.base import Signal as Signal
from auvsim.schema.base import _choices as _choices
from auvsim.schema.base import _dataclass_fields as _dataclass_fields
from auvsim.schema.base import _err as _err
from auvsim.schema.base import _factory_name as _factory_name
from auvsim.schema.base import _free_table as _free_table
from auvsim.schema.base import _got as _got
from auvsim.schema.base import _int as _int
from auvsim.schema.base import _matrix as _matrix
from auvsim.schema.base import _Options as _Options
from auvsim.schema.base import _param_table as _param_table
from auvsim.schema.base import _parse_number as _parse_number
from auvsim.schema.base import _real as _real
from auvsim.schema.base import _strings as _strings
from auvsim.schema.base import _table as _table
from auvsim.schema.base import _vec as _vec
from auvsim.schema.base import _weight as _weight
from auvsim.schema.constraints import (
    Constraints as Constraints,
)
from auvsim.schema.controller import CONSTRAINT_KEYS_READ as CONSTRAINT_KEYS_READ
from auvsim.schema.controller import CONTROLLER_MODELS as CONTROLLER_MODELS
from auvsim.schema.controller import FL_CONSTRAINT_METHODS as FL_CONSTRAINT_METHODS
from auvsim.schema.controller import FL_POLICIES as FL_POLICIES
from auvsim.schema.controller import QP_KEYS_READ as QP_KEYS_READ
from auvsim.schema.controller import SENSORLESS as SENSORLESS
from auvsim.schema.controller import AutopilotController as AutopilotController
from auvsim.schema.controller import CMPCController as CMPCController
from auvsim.schema.controller import ControllerSection as ControllerSection
from auvsim.schema.controller import FLController as FLController
from auvsim.schema.controller import FLOptions as FLOptions
from auvsim.schema.controller import IMPCController as IMPCController
from auvsim.schema.controller import PythonController as PythonController
from auvsim.schema.controller import TaylorController as TaylorController
from auvsim.schema.controller import TaylorOptions as TaylorOptions
from auvsim.schema.controller import _Controller as _Controller
from auvsim.schema.controller import _controller_tag as _controller_tag
from auvsim.schema.controller import _Laguerre as _Laguerre
from auvsim.schema.controller import _theta as _theta
from auvsim.schema.environment import CURRENT_PLANTS as CURRENT_PLANTS
from auvsim.schema.environment import CurrentVariation as CurrentVariation
from auvsim.schema.environment import Environment as Environment
from auvsim.schema.environment import OptCurrentVariation as OptCurrentVariation
from auvsim.schema.environment import _current as _current
from auvsim.schema.guidance import _DEFAULT_OUTPUTS as _DEFAULT_OUTPUTS
from auvsim.schema.guidance import GUIDED_PLANTS as GUIDED_PLANTS
from auvsim.schema.guidance import GuidanceSection as GuidanceSection
from auvsim.schema.guidance import _waypoints as _waypoints
from auvsim.schema.output import (
    Output as Output,
)
from auvsim.schema.plant import _FOSSEN_PARAMS as _FOSSEN_PARAMS
from auvsim.schema.plant import _HYDRO_SCALE as _HYDRO_SCALE
from auvsim.schema.plant import _NAME_TO_TAG as _NAME_TO_TAG
from auvsim.schema.plant import _REMUS_PARAMS as _REMUS_PARAMS
from auvsim.schema.plant import _TAGS as _TAGS
from auvsim.schema.plant import _TANK_PARAMS as _TANK_PARAMS
from auvsim.schema.plant import _THESIS_COEFFS as _THESIS_COEFFS
from auvsim.schema.plant import _VEHICLE_PARAMS as _VEHICLE_PARAMS
from auvsim.schema.plant import LINEAR_REMUS_OUTPUTS as LINEAR_REMUS_OUTPUTS
from auvsim.schema.plant import PLANT_BY_NAME as PLANT_BY_NAME
from auvsim.schema.plant import PLANT_MODELS as PLANT_MODELS
from auvsim.schema.plant import VEHICLE_OUTPUTS as VEHICLE_OUTPUTS
from auvsim.schema.plant import BallBeamPlant as BallBeamPlant
from auvsim.schema.plant import CSTRPlant as CSTRPlant
from auvsim.schema.plant import DiveTurnNonlinearPlant as DiveTurnNonlinearPlant
from auvsim.schema.plant import NoOptions as NoOptions
from auvsim.schema.plant import PlantSection as PlantSection
from auvsim.schema.plant import PythonPlant as PythonPlant
from auvsim.schema.plant import RemusDiveTurnPlant as RemusDiveTurnPlant
from auvsim.schema.plant import RemusLinearPlant as RemusLinearPlant
from auvsim.schema.plant import RemusMissionPlant as RemusMissionPlant
from auvsim.schema.plant import RemusPlant as RemusPlant
from auvsim.schema.plant import SymbolicPlantOptions as SymbolicPlantOptions
from auvsim.schema.plant import TanksLinearPlant as TanksLinearPlant
from auvsim.schema.plant import TanksPlant as TanksPlant
from auvsim.schema.plant import _diveturn_outputs as _diveturn_outputs
from auvsim.schema.plant import _hydro_scale as _hydro_scale
from auvsim.schema.plant import _outputs as _outputs
from auvsim.schema.plant import _Plant as _Plant
from auvsim.schema.plant import _plant_discriminator as _plant_discriminator
from auvsim.schema.plant import _plant_names as _plant_names
from auvsim.schema.plant import _plant_tag as _plant_tag
from auvsim.schema.plant import _RemusHydro as _RemusHydro
from auvsim.schema.plant import _vehicle_params as _vehicle_params
from auvsim.schema.qp import QPSection as QPSection
from auvsim.schema.qp import _method as _method
from auvsim.schema.scenario import OptEnvironment as OptEnvironment
from auvsim.schema.scenario import OptGuidance as OptGuidance
from auvsim.schema.scenario import Scenario as Scenario
from auvsim.schema.scenario import _sweep as _sweep
from auvsim.schema.sensors import _SENSOR_UNITS as _SENSOR_UNITS
from auvsim.schema.sensors import SENSOR_GROUPS as SENSOR_GROUPS
from auvsim.schema.sensors import OptSensors as OptSensors
from auvsim.schema.sensors import SensorEntry as SensorEntry
from auvsim.schema.sensors import Sensors as Sensors
from auvsim.schema.simulation import DisturbanceEntry as DisturbanceEntry
from auvsim.schema.simulation import OptSetpoints as OptSetpoints
from auvsim.schema.simulation import ReferenceModelEntry as ReferenceModelEntry
from auvsim.schema.simulation import SetpointEntry as SetpointEntry
from auvsim.schema.simulation import Simulation as Simulation
from auvsim.schema.validation import _ADAPTER as _ADAPTER
from auvsim.schema.validation import _field_models as _field_models
from auvsim.schema.validation import _loc as _loc
from auvsim.schema.validation import check_key_value as check_key_value
from auvsim.schema.validation import register_section as register_section
from auvsim.schema.validation import section_keys as section_keys
from auvsim.schema.validation import to_scenario_error as to_scenario_error
from auvsim.schema.validation import validate_model as validate_model

__all__ = [
    "MAX_SAMPLES",
    "Quantity",
    "Scenario",
    "check_key_value",
    "section_keys",
    "to_scenario_error",
    "validate_model",
]
