"""An aspect's calibration on the wire (planner.contract.CalibrationIn / CalibrationOut, PUT/GET
/models/{id}/aspects/{aspect}/calibration), to and from the servo's `Calibration`.

The J_v is probe-gn's layout, 4 rows
per target keypoint, so R fixes the target's size T = R / 4 and the static keypoints are indices
into it; the servo keeps them as a (T,) bool mask.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from planner.contract import CalibrationIn, CalibrationJacobian, CalibrationOut
from sim_worker.errors import InvalidArgument
from sim_worker.servo import Calibration, Epsilon
from sim_worker.servo.maths import GN_ROWS_PER_KEYPOINT

ARM_JOINTS = 7
FIELDS = ("jacobian", "static_keypoints", "epsilon_residual_px", "epsilon_potential")


def calibration_to_body(calibration: Calibration) -> dict[str, Any]:
    """The contract body (planner.contract.CalibrationIn, as JSON) of a measured calibration
    (J_v (4 T, 7), static (T,) bool, Epsilon)."""
    jac = np.asarray(calibration.jacobian, np.float64)
    static = np.asarray(calibration.static, bool)
    if jac.ndim != 2 or jac.shape[1] != ARM_JOINTS or jac.shape[0] % GN_ROWS_PER_KEYPOINT:
        raise InvalidArgument("jacobian", jac.shape, f"(4 T, {ARM_JOINTS})")
    if static.shape != (jac.shape[0] // GN_ROWS_PER_KEYPOINT,):
        raise InvalidArgument("static", static.shape, f"({jac.shape[0] // GN_ROWS_PER_KEYPOINT},)")
    return CalibrationIn(
        jacobian=CalibrationJacobian(rows=int(jac.shape[0]), cols=7, values=jac.tolist()),
        static_keypoints=[int(i) for i in np.flatnonzero(static)],
        epsilon_residual_px=_finite("epsilon_residual_px", calibration.epsilon.residual_px),
        epsilon_potential=_finite("epsilon_potential", calibration.epsilon.potential),
    ).model_dump(mode="json")


def calibration_from_body(
    body: CalibrationOut | Mapping[str, Any], where: str = "calibration"
) -> Calibration:
    """The servo's Calibration from a body the service returned. The checks are the schema's
    and those it cannot state (the values' shape against rows x cols, the static indices
    against T = rows / 4); a malformed body raises InvalidArgument naming the field
    (`calibration.jacobian.values`, ...)."""
    if isinstance(body, CalibrationOut):
        body = body.model_dump(mode="json")
    if not isinstance(body, Mapping):
        raise InvalidArgument(where, type(body).__name__, "a JSON object")
    missing = [f for f in FIELDS if f not in body]
    if missing:
        raise InvalidArgument(
            f"{where}.{missing[0]}", None, "present (fields: " + ", ".join(FIELDS) + ")"
        )
    jac = _jacobian(body["jacobian"], f"{where}.jacobian")
    size = jac.shape[0] // GN_ROWS_PER_KEYPOINT
    static = np.zeros(size, dtype=bool)
    indices = body["static_keypoints"]
    if not isinstance(indices, list):
        raise InvalidArgument(f"{where}.static_keypoints", indices, "a list of keypoint indices")
    for i in indices:
        if isinstance(i, bool) or not isinstance(i, int) or not 0 <= i < size:
            raise InvalidArgument(
                f"{where}.static_keypoints", i, f"an integer index in [0, {size}) (rows / 4)"
            )
        static[i] = True
    epsilon = Epsilon(
        potential=_number(body["epsilon_potential"], f"{where}.epsilon_potential"),
        residual_px=_number(body["epsilon_residual_px"], f"{where}.epsilon_residual_px"),
    )
    return Calibration(epsilon, jac, static)


def _jacobian(value: Any, where: str) -> np.ndarray:
    if not isinstance(value, Mapping):
        raise InvalidArgument(where, value, '{"rows": R, "cols": 7, "values": [[...]]}')
    rows, cols = value.get("rows"), value.get("cols")
    if isinstance(rows, bool) or not isinstance(rows, int) or rows <= 0:
        raise InvalidArgument(f"{where}.rows", rows, "a positive integer")
    if rows % GN_ROWS_PER_KEYPOINT:
        raise InvalidArgument(
            f"{where}.rows", rows, f"a multiple of {GN_ROWS_PER_KEYPOINT} (rows per keypoint)"
        )
    if cols != ARM_JOINTS:
        raise InvalidArgument(f"{where}.cols", cols, f"{ARM_JOINTS} (one per arm joint)")
    values = value.get("values")
    try:
        jac = np.array(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidArgument(
            f"{where}.values", "(not numeric)", f"{rows} x {cols} numbers"
        ) from exc
    if jac.shape != (rows, cols):
        raise InvalidArgument(f"{where}.values", f"shape {jac.shape}", f"({rows}, {cols})")
    if not np.all(np.isfinite(jac)):
        raise InvalidArgument(f"{where}.values", "a non-finite entry", "finite numbers")
    return jac


def _number(value: Any, where: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InvalidArgument(where, value, "a finite number >= 0")
    return _finite(where, float(value))


def _finite(where: str, value: float) -> float:
    if not math.isfinite(value) or value < 0.0:
        raise InvalidArgument(where, value, "a finite number >= 0")
    return float(value)
