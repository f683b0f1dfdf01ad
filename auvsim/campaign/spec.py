"""The campaign file: a typed schema (pydantic, unknown keys forbidden) and the run plan it expands to.

A campaign is a base scenario, a grid (``[vary]``, as ``auvsim sweep --vary``) and random draws
(``[[draw]]``), ``samples`` of them per grid point, seeded by ``seed``::

    description = "..."
    scenario = "remus_impc_dive10"          # a shipped name, or a path relative to this file
    set = ["simulation.duration=60"]        # overrides of every run (optional)
    samples = 200
    seed = 14

    [vary]
    "controller.open_loop_interval" = [0.25, 0.5]

    [[draw]]
    keys = ["plant.params.Y_vv", "plant.params.Z_ww"]   # one factor for the group (or key = "...")
    dist = "normal"                                      # uniform | normal | truncnormal | choice | integers
    mean = 1.0
    std = 0.05
    relative = true                                      # the value set is factor × the base value

Random numbers: draw ``j`` of sample ``s`` comes from ``numpy.random.SeedSequence(seed, spawn_key=(s, j))``
(= ``SeedSequence(seed).spawn(s + 1)[s].spawn(j + 1)[j]``), so sample ``s`` is the same whatever executes
it, in whatever order, and whatever the total number of samples; every grid point sees the same samples
(common random numbers). Run ``k = grid_index × samples + s``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import tomllib
from collections.abc import Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from auvsim.errors import ScenarioError

__all__ = [
    "CAMPAIGN_DIR",
    "Campaign",
    "Draw",
    "Plan",
    "Run",
    "list_campaigns",
    "load_campaign",
    "make_plan",
    "resolve_campaign_path",
    "run_hash",
]

CAMPAIGN_DIR = Path(__file__).resolve().parents[2] / "scenarios" / "campaigns"

Dist = Literal["uniform", "normal", "truncnormal", "choice", "integers"]
#: the largest |low|, |high| of an ``integers`` draw: numpy's int64 draws (``rng.integers(low, high, endpoint=True)``)
INTEGERS_BOUND = 2**62

#: the parameters each distribution takes (all required)
DIST_PARAMS: dict[str, tuple[str, ...]] = {
    "uniform": ("low", "high"),
    "normal": ("mean", "std"),
    "truncnormal": ("mean", "std", "low", "high"),
    "choice": ("values",),
    "integers": ("low", "high"),
}


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, strict=False)


class Draw(_Strict):
    """One random draw: a key (or a group of keys sharing one number) and its distribution."""

    key: str | None = None
    keys: list[str] | None = None
    dist: Dist
    mean: float | None = None
    std: float | None = None
    low: float | None = None
    high: float | None = None
    values: list[Any] | None = None
    relative: bool = False

    @model_validator(mode="after")
    def _check(self) -> Draw:
        if (self.key is None) == (self.keys is None):
            raise ValueError("give exactly one of key (one key) or keys (a group sharing one drawn number)")
        if self.keys is not None and not self.keys:
            raise ValueError("keys: empty list")
        need = DIST_PARAMS[self.dist]
        for p in ("mean", "std", "low", "high", "values"):
            given = getattr(self, p) is not None
            if p in need and not given:
                raise ValueError(f"dist = {self.dist!r} needs {', '.join(need)}; missing {p}")
            if p not in need and given:
                raise ValueError(f"dist = {self.dist!r} takes {', '.join(need)}, not {p}")
        for p in ("mean", "std", "low", "high"):
            v = getattr(self, p)
            if v is not None and not math.isfinite(v):
                raise ValueError(f"{p} must be finite, got {v}")
        if self.std is not None and self.std < 0:
            raise ValueError(f"std must be >= 0, got {self.std}")
        if self.low is not None and self.high is not None and self.low > self.high:
            raise ValueError(f"low ({self.low}) > high ({self.high})")
        if self.dist == "truncnormal" and (self.std == 0 or self.low == self.high):
            raise ValueError("truncnormal needs std > 0 and low < high")
        if self.dist == "integers" and any(v != int(v) for v in (self._param("low"), self._param("high"))):
            raise ValueError("integers: low and high must be integers")
        if self.dist == "integers" and any(abs(v) > INTEGERS_BOUND for v in (self._param("low"), self._param("high"))):
            # numpy draws int64: a bound past 2**63 passed this check and then failed inside numpy, after the plan
            raise ValueError(
                f"integers: low and high must lie within ±{INTEGERS_BOUND} (int64), got {self.low}, {self.high}"
            )
        if self.dist == "choice" and not self.values:
            raise ValueError("choice needs a non-empty list of values")
        if (
            self.relative
            and self.dist == "choice"
            and not all(isinstance(v, int | float) and not isinstance(v, bool) for v in self.values or [])
        ):
            raise ValueError("relative = true multiplies the base value: choice values must be numbers")
        return self

    @property
    def targets(self) -> list[str]:
        """The keys this draw sets."""
        return [self.key] if self.key is not None else list(self.keys or [])

    def _param(self, name: str) -> float:
        """A number the distribution takes (``_check`` made sure it is given)."""
        v = getattr(self, name)
        assert v is not None, name
        return v

    def sample(self, rng: np.random.Generator) -> Any:
        """One value (a factor when ``relative``) from ``rng``."""
        if self.dist == "uniform":
            return float(rng.uniform(self._param("low"), self._param("high")))
        if self.dist == "normal":
            return float(self._param("mean") + self._param("std") * rng.standard_normal())
        if self.dist == "truncnormal":
            from scipy.special import ndtr, ndtri

            mean, std, low, high = (self._param(p) for p in ("mean", "std", "low", "high"))
            a, b = ndtr((low - mean) / std), ndtr((high - mean) / std)
            x = float(mean + std * ndtri(a + (b - a) * rng.random()))
            return min(max(x, low), high)
        if self.dist == "integers":
            return int(rng.integers(int(self._param("low")), int(self._param("high")), endpoint=True))
        values = self.values
        assert values is not None  # dist == "choice": _check made sure of a non-empty list
        return values[int(rng.integers(len(values)))]


class Campaign(_Strict):
    """A campaign file (``scenarios/campaigns/NAME.toml``)."""

    description: str = ""
    scenario: str
    set: list[str] = Field(default_factory=list)
    vary: dict[str, list[Any]] = Field(default_factory=dict)
    draw: list[Draw] = Field(default_factory=list)
    samples: int = 1
    seed: int = 0
    batch_size: int | None = None

    @field_validator("samples")
    @classmethod
    def _samples(cls, v: int) -> int:
        if v < 1:
            raise ValueError(f"samples must be >= 1, got {v}")
        return v

    @field_validator("seed")
    @classmethod
    def _seed(cls, v: int) -> int:
        if v < 0:
            raise ValueError(f"seed must be >= 0, got {v}")
        return v

    @field_validator("batch_size")
    @classmethod
    def _batch(cls, v: int | None) -> int | None:
        if v is not None and v < 1:
            raise ValueError(f"batch_size must be >= 1, got {v}")
        return v


def _error(exc: ValidationError, source: str | None) -> ScenarioError:
    e = exc.errors(include_url=False)[0]
    loc = [str(x) for x in e["loc"]]
    if loc[:1] == ["draw"] and len(loc) > 1:
        loc = [f"draw[{loc[1]}]", *loc[2:]]
    key = ".".join(loc) or None
    msg = e["msg"].removeprefix("Value error, ")
    if e["type"] == "extra_forbidden":
        msg = "unknown key"
    elif e["type"] == "missing":
        msg = "missing required key"
    elif "input" in e and e["type"] not in ("value_error",):
        msg = f"{msg}, got {e['input']!r}"[:300]
    return ScenarioError(msg, source=source, key=key)


def list_campaigns(directory: Path = CAMPAIGN_DIR) -> list[str]:
    """Names (file stems) of the shipped campaigns, sorted."""
    return sorted(p.stem for p in directory.glob("*.toml"))


def resolve_campaign_path(name_or_path: str | Path, directory: Path = CAMPAIGN_DIR) -> Path:
    """A campaign's file from a path or a shipped name (``scenarios/campaigns/NAME.toml``)."""
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        if not p.is_file():
            raise ScenarioError(f"campaign file {p} does not exist")
        return p
    cand = directory / f"{name_or_path}.toml"
    if cand.is_file():
        return cand
    close = [n for n in list_campaigns(directory) if str(name_or_path) in n]
    hint = f"; did you mean {', '.join(close)}?" if close else f"; shipped: {', '.join(list_campaigns(directory))}"
    raise ScenarioError(f"unknown campaign {str(name_or_path)!r}{hint}")


def load_campaign(name_or_path: str | Path, *, samples: int | None = None) -> tuple[Campaign, Path]:
    """Read and validate a campaign file (``samples`` overrides the file's).

    Returns
    -------
    (Campaign, Path)

    Raises
    ------
    ScenarioError
        Naming the file and the key: unknown keys, impossible distribution parameters, zero samples.
    """
    path = resolve_campaign_path(name_or_path)
    try:
        raw = tomllib.loads(path.read_text())
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"cannot read the campaign: {exc}", source=str(path)) from None
    if samples is not None:
        raw["samples"] = samples
    try:
        return Campaign.model_validate(raw), path
    except ValidationError as exc:
        raise _error(exc, str(path)) from None


@dataclasses.dataclass(frozen=True)
class Run:
    """One run of a plan: its index, grid point, sample, overrides and the values they set."""

    index: int
    grid: int
    sample: int
    overrides: tuple[str, ...]  # grid then draw overrides (the campaign's ``set`` comes first, in Plan.base)
    values: dict[str, Any]
    hash: str


@dataclasses.dataclass
class Plan:
    """Every run of a campaign, in run order, and what identifies them."""

    campaign: Campaign
    source: str
    scenario_path: str
    raw: dict  # the base scenario as read (extends merged), sent to the workers
    base: tuple[str, ...]
    scenario_hash: str
    campaign_id: str
    runs: list[Run]
    value_types: dict[str, str]
    grid_keys: list[str]
    draw_keys: list[str]

    @property
    def n_grid(self) -> int:
        """Number of grid points."""
        return len(self.runs) // self.campaign.samples if self.runs else 0


def _digest(obj: Any) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()


def run_hash(scenario_hash: str, overrides: Sequence[str], sample: int) -> str:
    """A run's identity: the resolved base scenario, the run's overrides and its sample index."""
    return _digest({"scenario": scenario_hash, "overrides": list(overrides), "sample": sample})[:24]


def _lookup(cfg: dict, key: str) -> Any:
    node: Any = cfg
    for p in key.split("."):
        if not isinstance(node, dict) or p not in node:
            return None
        node = node[p]
    return node


def _param_default(cfg: dict, key: str) -> Any:
    """The dataclass default of ``plant.params.NAME`` when the scenario does not give it."""
    parts = key.split(".")
    if parts[:2] != ["plant", "params"] or len(parts) != 3:
        return None
    plant = str(cfg.get("plant", {}).get("name", ""))
    P: type
    if "remus" in plant:
        from auvsim.remus.params import RemusParams

        P = RemusParams
    elif "tanks" in plant:
        from auvsim.plants.tanks import TankParams

        P = TankParams
    else:
        return None
    fields = {f.name: f for f in dataclasses.fields(P)}
    if parts[2] not in fields:
        return None
    return getattr(P(), parts[2])


def _check_draw_key(key: str, where: str, source: str) -> None:
    from auvsim.sweepgrid import check_key

    try:
        check_key(key)
    except ScenarioError as exc:
        raise ScenarioError(
            f"{where}: {str(exc).removeprefix('--vary: ').removeprefix('--vary ')}", source=source, key=key
        ) from None


def _type_of(values: list[Any]) -> str:
    if all(isinstance(v, bool) for v in values):
        return "bool"
    if all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        return "int"
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return "float"
    return "str"


def _check_draws(draws: Sequence[Draw], seen: set[str], source: str) -> None:
    """Every draw's keys against the schema, none set twice (``seen``: the grid's keys), a fixed draw's first
    value against its key's type."""
    for j, d in enumerate(draws):
        for key in d.targets:
            _check_draw_key(key, f"draw[{j}]", source)
            if key in seen:
                raise ScenarioError(
                    f"draw[{j}]: {key} is set twice (by the grid or another draw)", source=source, key=key
                )
            seen.add(key)
            if not d.relative and len(key.split(".")) == 2:
                from auvsim.schema import check_key_value

                probe: list[Any] = (d.values or []) if d.dist == "choice" else [d.low if d.low is not None else d.mean]
                for v in probe:
                    try:
                        check_key_value(key, int(v) if d.dist == "integers" else v)
                    except ScenarioError as exc:
                        raise ScenarioError(f"draw[{j}]: {exc}", source=source, key=key) from None


def _relative_bases(draws: Sequence[Draw], cfg: dict, source: str) -> dict[str, float]:
    """The base values a relative draw multiplies, at one grid point's scenario ``cfg``, by key."""
    bases: dict[str, float] = {}
    for j, d in enumerate(draws):
        if d.relative:
            for key in d.targets:
                b = _lookup(cfg, key)
                if b is None:
                    b = _param_default(cfg, key)
                if isinstance(b, bool) or not isinstance(b, int | float):
                    raise ScenarioError(
                        f"draw[{j}]: relative = true multiplies the base value, but the scenario "
                        f"has no number at {key} (got {b!r})",
                        source=source,
                        key=key,
                    )
                bases[key] = float(b)
    return bases


def make_plan(campaign: Campaign, source: str | Path) -> Plan:
    """Expand a campaign into its runs and validate it before anything runs.

    Every key of ``vary`` and ``draw`` is checked against the scenario schema; the whole scenario is
    validated once per grid point with the draws of sample 0 applied (the structure every sample shares);
    relative draws need a numeric base value.

    Raises
    ------
    ScenarioError
        Naming the campaign file and the key.
    """
    from auvsim.scenario import _read, apply_overrides, load_scenario, resolve_path, validate
    from auvsim.sweepgrid import format_value, grid, parse_vary

    source = str(source)
    name = campaign.scenario
    cand = Path(source).parent / name
    spath = cand if name.endswith(".toml") and cand.is_file() else None
    try:
        path = spath or resolve_path(name)
    except ScenarioError as exc:
        raise ScenarioError(f"scenario: {exc}", source=source, key="scenario") from None
    raw = _read(path)
    try:
        base_cfg = load_scenario(str(path), campaign.set)
    except ScenarioError as exc:
        raise ScenarioError(f"set: {exc}", source=source, key="set") from None
    try:
        vary = parse_vary(campaign.vary) if campaign.vary else {}
    except ScenarioError as exc:
        raise ScenarioError(f"vary: {exc}", source=source, key=f"vary.{exc.key}" if exc.key else "vary") from None
    _check_draws(campaign.draw, set(vary), source)
    cfg_for_hash = {k: v for k, v in base_cfg.items() if k != "source"}
    scenario_hash = _digest(cfg_for_hash)
    points = grid(vary) if vary else [[]]
    combos = list(itertools.product(*vary.values())) if vary else [()]
    samples = campaign.samples
    draws = [
        [
            d.sample(np.random.default_rng(np.random.SeedSequence(campaign.seed, spawn_key=(s, j))))
            for j, d in enumerate(campaign.draw)
        ]
        for s in range(samples)
    ]
    runs: list[Run] = []
    for g, (ov, combo) in enumerate(zip(points, combos, strict=True)):
        try:
            cfg_g = load_scenario(str(path), [*campaign.set, *ov])
        except ScenarioError as exc:
            raise ScenarioError(f"grid point {', '.join(ov)}: {exc}", source=source, key=exc.key) from None
        bases = _relative_bases(campaign.draw, cfg_g, source)
        grid_vals = dict(zip(vary, combo, strict=True))
        for s in range(samples):
            vals: dict[str, Any] = dict(grid_vals)
            dov: list[str] = []
            for j, d in enumerate(campaign.draw):
                x = draws[s][j]
                for key in d.targets:
                    v = bases[key] * x if d.relative else x
                    vals[key] = v
                    if d.relative:
                        vals[f"factor:{key}"] = x
                    dov.append(f"{key}={format_value(v)}")
            full = (*ov, *dov)
            if s == 0:
                try:
                    validate(apply_overrides(raw, [*campaign.set, *full], source=str(path)), source=str(path))
                except ScenarioError as exc:
                    raise ScenarioError(f"draws applied to {name}: {exc}", source=source, key=exc.key) from None
            runs.append(
                Run(
                    index=g * samples + s,
                    grid=g,
                    sample=s,
                    overrides=full,
                    values=vals,
                    hash=run_hash(scenario_hash, full, s),
                )
            )
    keys = list(dict.fromkeys(k for r in runs[:1] for k in r.values))
    value_types = {k: _type_of([r.values[k] for r in runs]) for k in keys}
    spec = campaign.model_dump(exclude={"samples", "batch_size", "description"})
    campaign_id = _digest({"campaign": spec, "scenario": scenario_hash})[:16]
    return Plan(
        campaign=campaign,
        source=source,
        scenario_path=str(path),
        raw=raw,
        base=tuple(campaign.set),
        scenario_hash=scenario_hash,
        campaign_id=campaign_id,
        runs=runs,
        value_types=value_types,
        grid_keys=list(vary),
        draw_keys=[k for d in campaign.draw for k in d.targets],
    )
