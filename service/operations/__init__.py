"""What the routes do: parse -> planner / repository -> rows, one module per resource.

Each function runs inside the request's one transaction (the caller's session). Routes stay thin.
"""

from __future__ import annotations

from service.operations.aspects import (
    add_aspect,
    check_matrix,
    patch_aspect,
    put_calibration,
    put_jacobian,
    put_observation,
)
from service.operations.beliefs import (
    BeliefContext,
    create_belief,
    load_belief,
    next_action,
    predict_belief,
    predict_free_belief,
    update_belief,
    update_free_belief,
)
from service.operations.models import (
    add_edge,
    create_model,
    domain_model,
    model_json,
    model_out,
    patch_edge,
)
from service.operations.plans import (
    analyse,
    plan,
)
from service.operations.trials import (
    accept_result,
    create_trial,
    result_digest,
)

__all__ = [
    "BeliefContext",
    "accept_result",
    "add_aspect",
    "add_edge",
    "analyse",
    "check_matrix",
    "create_belief",
    "create_model",
    "create_trial",
    "domain_model",
    "load_belief",
    "model_json",
    "model_out",
    "next_action",
    "patch_aspect",
    "patch_edge",
    "plan",
    "predict_belief",
    "predict_free_belief",
    "put_calibration",
    "put_jacobian",
    "put_observation",
    "result_digest",
    "update_belief",
    "update_free_belief",
]
