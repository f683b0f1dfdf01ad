"""``[qp]``: the QP method, its options (checked by a probe solve) and the shortcut."""

from __future__ import annotations

from typing import Annotated, Any

from pydantic import (
    Field,
    PlainValidator,
    StrictBool,
    model_validator,
)
from pydantic_core import PydanticCustomError

from auvsim.schema.base import Section, _err, _got, _table


# --------------------------------------------------------------------------------------- [qp]
def _method(v: Any) -> str:
    from controllers.qp import available_methods

    if not isinstance(v, str):
        raise _err("choice", f"expected a string naming a QP method ({', '.join(available_methods())}), got {_got(v)}")
    methods = available_methods()
    if v not in methods and v != "daqp_qpsolvers":
        from controllers.qp.backends import BACKENDS

        missing = [f"{b} (pip install {pkg})" for b, pkg in BACKENDS.items() if b not in methods]
        hint = f"; not installed: {', '.join(missing)}" if missing else ""
        raise _err("choice", f"expected one of {', '.join(methods)}{hint}, got {v!r}")
    return v


class QPSection(Section):
    """``method`` defaults to each design's own (``daqp``); ``shortcut = false`` solves the QP even when the
    unconstrained optimum is feasible."""

    method: Annotated[Any, PlainValidator(_method)] = None
    options: Annotated[Any, PlainValidator(_table)] = Field(default_factory=dict)
    shortcut: StrictBool = True

    @model_validator(mode="after")
    def _options_known(self) -> QPSection:
        """Every option is one the method takes, with a value it accepts (a probe solve of a 1×1 QP with one
        row), so a bad option stops the scenario here instead of at the run's first QP."""
        if not self.options:
            return self
        import numpy as np

        from controllers.errors import ControllersError
        from controllers.qp import DEFAULT_METHOD, QP, method_options, solve

        method = self.method or DEFAULT_METHOD
        valid = method_options(method)
        for k in self.options:
            if k not in valid:
                raise PydanticCustomError(
                    "unknown_option",
                    "unknown option {key} of QP method {method}; it takes: {valid}",
                    {"key": k, "method": method, "valid": ", ".join(sorted(valid)) or "(none)"},
                )
        try:
            solve(QP(np.eye(1), np.ones(1), np.ones((1, 1)), np.ones(1)), method=method, **self.options)
        except (ControllersError, TypeError, ValueError) as exc:
            raise _err("option", f"QP method {method!r} rejects options {self.options}: {exc}") from None
        return self
