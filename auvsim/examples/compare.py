"""The README's comparison of the example controllers with the shipped designs (``python -m auvsim.examples.compare``).

Each pair runs on the same plant, set-point schedule and duration: PID (``extruder_python_pid``) against
CMPC (``extruder_cmpc_case2``), LQR (``remus_python_lqr``) against IMPC (``remus_impc_dive10``).
"""

from __future__ import annotations

import numpy as np

__all__ = ["PAIRS", "comparison", "markdown"]

#: (user controller's scenario, shipped scenario) on the same set-point
PAIRS = (("extruder_python_pid", "extruder_cmpc_case2"), ("remus_python_lqr", "remus_impc_dive10"))


def comparison(names: tuple[str, ...] | None = None) -> list[dict]:
    """One row per scenario: per-output IAE and 10–90 % rise time (s, of the last set-point step), the
    peak |u| per input (plant units; the REMUS fins in degrees) and the largest limit violation."""
    import auvsim

    names = names or tuple(n for pair in PAIRS for n in pair)
    rows = []
    for name in names:
        sc = auvsim.load_scenario(name)
        traj = auvsim.run(sc)
        m = traj.metrics()
        peak = np.abs(traj.u).max(axis=1)
        units = list(traj.names["inputs"])
        if name.startswith("remus"):
            peak = np.degrees(peak)
        ctrl = sc.config["controller"]
        rows.append(
            {
                "scenario": name,
                "controller": ctrl.get("factory", ctrl["type"]),
                "iae": [o["iae"] for o in m["outputs"]],
                "rise": [o["rise_time"] for o in m["outputs"]],
                "outputs": [o["name"] for o in m["outputs"]],
                "peak_u": peak.tolist(),
                "inputs": units,
                "violation": max(m["constraints"].values(), default=0.0),
            }
        )
    return rows


def _f(v: float | None) -> str:
    return "–" if v is None else f"{v:.3g}"


def markdown(rows: list[dict]) -> str:
    """The rows as the README's table."""
    lines = [
        "| scenario | controller | IAE per output | rise time per output (s) | peak \\|u\\| per input | "
        "largest limit violation |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| `{r['scenario']}` | {r['controller']} | {' / '.join(_f(v) for v in r['iae'])} | "
            f"{' / '.join(_f(v) for v in r['rise'])} | {' / '.join(_f(v) for v in r['peak_u'])} | "
            f"{_f(r['violation'])} |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    print(markdown(comparison()))
