"""The Python client of the atg service, built on the wire contract (planner.contract).

Every method takes and returns the contract's pydantic models, so a script and the worker
speak the same bodies the service validates (`/docs` lists their fields). The worker uses it and
never opens the database. Connection failures are retried with exponential backoff up to
`retry_s` seconds in total, so a worker survives a service restart; HTTP error statuses are not
retried (they are answers) and raise ServiceRejected with the service's message.

    from sim_worker.remote.client import ServiceClient
    from planner.contract import PlanIn, TrialIn

    with ServiceClient("http://127.0.0.1:8000") as atg:
        plan = atg.plan(1, PlanIn(goal="pregrasp", structure="funnel-slide-funnel"))
        trial = atg.create_trial(TrialIn(model_id=1, start="tool-in-view", goal="pregrasp",
                                         structure="funnel-slide-funnel"))
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any, TypeVar

import httpx
from pydantic import BaseModel, ValidationError

from planner import contract as c
from sim_worker.errors import InvalidRequest, LeaseLost, ServiceRejected, ServiceUnavailable

JsonDict = dict[str, Any]
M = TypeVar("M", bound=BaseModel)
#: A request body: a contract model, or the same fields as a mapping (validated on the way out).
Body = BaseModel | Mapping[str, Any]


def _detail(response: httpx.Response) -> str:
    try:
        body = response.json()
    except ValueError:
        return response.text[:300] or response.reason_phrase
    if isinstance(body, dict) and "detail" in body:
        detail = body["detail"]
        if isinstance(detail, list):  # FastAPI's validation errors
            parts = []
            for item in detail:
                if isinstance(item, dict):
                    loc = ".".join(str(p) for p in item.get("loc", []) if p != "body")
                    parts.append(f"{loc}: {item.get('msg', '')}")
            return "; ".join(parts) or str(detail)
        return str(detail)
    return str(body)[:300]


class ServiceClient:
    """A thin, typed wrapper over the service's REST API.

    base_url: for example "http://127.0.0.1:8000".
    token: sent as `Authorization: Bearer <token>` when given.
    retry_s: how long connection failures are retried before ServiceUnavailable.
    """

    def __init__(
        self,
        base_url: str,
        token: str | None = None,
        timeout_s: float = 10.0,
        retry_s: float = 30.0,
        transport: httpx.BaseTransport | None = None,
    ) -> None:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.base_url = base_url.rstrip("/")
        self.retry_s = retry_s
        self._http = httpx.Client(
            base_url=self.base_url, headers=headers, timeout=timeout_s, transport=transport
        )

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> ServiceClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- plumbing ---------------------------------------------------------------------------

    def request(
        self,
        method: str,
        path: str,
        json: object | None = None,
        params: Mapping[str, Any] | None = None,
        ok: tuple[int, ...] = (200, 201, 204),
    ) -> httpx.Response:
        """One call, retried with backoff on connection errors only."""
        deadline = time.monotonic() + self.retry_s
        delay_s = 0.2
        while True:
            try:
                response = self._http.request(method, path, json=json, params=params)
            except httpx.TransportError as exc:
                if time.monotonic() + delay_s > deadline:
                    raise ServiceUnavailable(self.base_url, str(exc) or type(exc).__name__) from exc
                time.sleep(delay_s)
                delay_s = min(delay_s * 2.0, 5.0)
                continue
            if response.status_code not in ok:
                raise ServiceRejected(method, path, response.status_code, _detail(response))
            return response

    def _json(self, method: str, path: str, json: object | None = None, **kw: Any) -> JsonDict:
        response = self.request(method, path, json=json, **kw)
        if response.status_code == 204:
            return {}
        body = response.json()
        if not isinstance(body, dict):
            raise ServiceRejected(method, path, response.status_code, "expected a JSON object")
        return body

    def _call(
        self,
        method: str,
        path: str,
        out: type[M],
        body: Body | None = None,
        into: type[BaseModel] | None = None,
        **kw: Any,
    ) -> M:
        """One call whose request is `body` (validated as `into` when it is a mapping) and whose
        answer is parsed as `out`; a body the service should never send raises
        ServiceRejected naming the field."""
        payload = _payload(body, into)
        answer = self._json(method, path, json=payload, **kw)
        try:
            return out.model_validate(answer)
        except ValidationError as exc:
            raise ServiceRejected(method, path, 200, f"unexpected answer: {exc}") from None

    # -- health and models --------------------------------------------------------------------

    def health(self) -> c.Health:
        return self._call("GET", "/healthz", c.Health)

    def create_model(self, body: Body) -> c.ModelOut:
        """POST /models: a ModelIn (planner.model_to_body gives one of a planner model)."""
        return self._call("POST", "/models", c.ModelOut, body, c.ModelIn)

    def get_model(self, model_id: int) -> c.ModelOut:
        return self._call("GET", f"/models/{model_id}", c.ModelOut)

    def delete_model(self, model_id: int) -> None:
        self.request("DELETE", f"/models/{model_id}")

    def put_observation(self, model_id: int, aspect: str, body: Body) -> c.ObservationOut:
        path = f"/models/{model_id}/aspects/{aspect}/observation"
        return self._call("PUT", path, c.ObservationOut, body, c.ObservationIn)

    def get_observation(self, model_id: int, aspect: str) -> c.ObservationOut:
        path = f"/models/{model_id}/aspects/{aspect}/observation"
        return self._call("GET", path, c.ObservationOut)

    def get_jacobian(self, model_id: int, aspect: str) -> c.JacobianOut | None:
        """The aspect's memorised visuomotor Jacobian, or None when none has been learned yet."""
        path = f"/models/{model_id}/aspects/{aspect}/jacobian"
        return self._optional(path, c.JacobianOut)

    def put_jacobian(self, model_id: int, aspect: str, body: Body) -> c.JacobianOut:
        path = f"/models/{model_id}/aspects/{aspect}/jacobian"
        return self._call("PUT", path, c.JacobianOut, body, c.JacobianIn)

    def put_calibration(self, model_id: int, aspect: str, body: Body) -> c.CalibrationOut:
        """Store the aspect's calibration (J_v, static keypoints, ε) measured at build time."""
        path = f"/models/{model_id}/aspects/{aspect}/calibration"
        return self._call("PUT", path, c.CalibrationOut, body, c.CalibrationIn)

    def get_calibration(self, model_id: int, aspect: str) -> c.CalibrationOut | None:
        """The aspect's stored calibration, or None when none is stored (404)."""
        return self._optional(f"/models/{model_id}/aspects/{aspect}/calibration", c.CalibrationOut)

    def _optional(self, path: str, out: type[M]) -> M | None:
        response = self.request("GET", path, ok=(200, 404))
        if response.status_code == 404:
            return None
        try:
            return out.model_validate(response.json())
        except (ValueError, ValidationError) as exc:
            raise ServiceRejected("GET", path, 200, f"unexpected answer: {exc}") from None

    def plan(self, model_id: int, goal: str, structure: str, start: str | None = None) -> c.PlanOut:
        """POST /models/{id}/plan: a certified plan from `start` (default: the model's first
        aspect) to `goal` with `structure` (planner.Structure)."""
        body = {"goal": goal, "structure": structure, "start": start}
        return self._call("POST", f"/models/{model_id}/plan", c.PlanOut, body, c.PlanIn)

    # -- beliefs ------------------------------------------------------------------------------

    def create_belief(
        self, model_ids: Sequence[int], prior: Sequence[c.Hypothesis] | None = None
    ) -> c.BeliefOut:
        """POST /beliefs over the candidate models (a uniform prior unless `prior` is given)."""
        body = c.BeliefIn(models=list(model_ids), prior=None if prior is None else list(prior))
        return self._call("POST", "/beliefs", c.BeliefOut, body)

    def predict(self, belief_id: int, action: str, slip: float = 0.0) -> c.BeliefOut:
        body = {"action": action, "slip": slip}
        return self._call("POST", f"/beliefs/{belief_id}/predict", c.BeliefOut, body, c.PredictIn)

    def update_likelihoods(
        self, belief_id: int, likelihoods: Sequence[c.Likelihood]
    ) -> c.BeliefOut:
        body = c.LikelihoodUpdate(likelihoods=list(likelihoods))
        return self._call("POST", f"/beliefs/{belief_id}/update", c.BeliefOut, body)

    def get_belief(self, belief_id: int) -> c.BeliefOut:
        return self._call("GET", f"/beliefs/{belief_id}", c.BeliefOut)

    def belief_history(self, belief_id: int) -> c.BeliefHistoryOut:
        """Every create, predict and update of the belief."""
        return self._call("GET", f"/beliefs/{belief_id}/history", c.BeliefHistoryOut)

    def next_action(self, belief_id: int, body: Body | None = None) -> c.NextActionOut:
        """The action the belief's policy chooses (a NextActionIn: policy, horizon, seed ...)."""
        path = f"/beliefs/{belief_id}/next-action"
        return self._call("POST", path, c.NextActionOut, body or {}, c.NextActionIn)

    # -- experiments ----------------------------------------------------------------------------

    def create_experiment(self, body: Body) -> c.ExperimentOut:
        """POST /experiments: an ExperimentIn (kind, model, params, seed)."""
        return self._call("POST", "/experiments", c.ExperimentOut, body, c.ExperimentIn)

    def get_experiment(self, experiment_id: int) -> c.ExperimentOut:
        """The experiment with its progress and, once done, its typed summary."""
        return self._call("GET", f"/experiments/{experiment_id}", c.ExperimentOut)

    def list_experiments(self, limit: int = 50, offset: int = 0) -> c.ExperimentList:
        """One page of experiments (without their summaries)."""
        params = {"limit": limit, "offset": offset}
        return self._call("GET", "/experiments", c.ExperimentList, params=params)

    def get_experiment_cases(self, experiment_id: int) -> c.CaseList:
        """Every case of the experiment with its trial's outcome."""
        return self._call("GET", f"/experiments/{experiment_id}/cases", c.CaseList)

    def get_experiment_plot(self, experiment_id: int, name: str) -> bytes:
        """One of the experiment's figures (PNG bytes), by its name in `plots`."""
        return self.request("GET", f"/experiments/{experiment_id}/plots/{name}.png").content

    # -- trials and the worker protocol -------------------------------------------------------

    def create_trial(self, body: Body) -> c.TrialOut:
        """POST /trials: a TrialIn (a manipulate trial of a model, or an identify kind)."""
        return self._call("POST", "/trials", c.TrialOut, body, c.TrialIn)

    def get_trial(self, trial_id: int) -> c.TrialOut:
        return self._call("GET", f"/trials/{trial_id}", c.TrialOut)

    def list_trials(self, limit: int = 50, offset: int = 0) -> c.TrialList:
        params = {"limit": limit, "offset": offset}
        return self._call("GET", "/trials", c.TrialList, params=params)

    def get_trial_image(self, trial_id: int, name: str) -> bytes:
        """A picture a trial's result carried (PNG bytes), by its name in `result.images`."""
        return self.request("GET", f"/trials/{trial_id}/images/{name}.png").content

    def get_trial_video(self, trial_id: int) -> bytes:
        """A trial's head-camera video (WebM bytes); ServiceRejected 404 when it has none."""
        return self.request("GET", f"/trials/{trial_id}/video").content

    def claim(self, worker_id: str, lease_s: float) -> c.ClaimOut | None:
        """A leased trial with its token, or None when nothing is queued."""
        body = _payload({"worker_id": worker_id, "lease_s": lease_s}, c.ClaimIn)
        response = self.request("POST", "/workers/claim", json=body, ok=(200, 204))
        if response.status_code == 204:
            return None
        try:
            return c.ClaimOut.model_validate(response.json())
        except (ValueError, ValidationError) as exc:
            raise ServiceRejected("POST", "/workers/claim", 200, f"unexpected: {exc}") from None

    def _leased(
        self, trial_id: int, what: str, body: Body, into: type[BaseModel], out: type[M]
    ) -> M:
        try:
            return self._call("POST", f"/trials/{trial_id}/{what}", out, body, into)
        except ServiceRejected as exc:
            if exc.status == 409:
                raise LeaseLost(trial_id, exc.detail) from exc
            raise

    def heartbeat(self, trial_id: int, lease_token: str) -> c.HeartbeatOut:
        body = {"lease_token": lease_token}
        return self._leased(trial_id, "heartbeat", body, c.LeaseIn, c.HeartbeatOut)

    def release(self, trial_id: int, lease_token: str) -> c.TrialOut:
        return self._leased(
            trial_id, "release", {"lease_token": lease_token}, c.LeaseIn, c.TrialOut
        )

    def predict_trial_belief(
        self, trial_id: int, lease_token: str, action: str, slip: float = 0.0
    ) -> c.BeliefOut:
        """Predict the trial's one belief through an executed action (LeaseLost once lost), with
        the probability `slip` of landing in an aspect its edges do not name."""
        body = {"lease_token": lease_token, "action": action, "slip": slip}
        return self._leased(trial_id, "belief/predict", body, c.TrialPredictIn, c.BeliefOut)

    def update_trial_belief(
        self, trial_id: int, lease_token: str, likelihoods: Sequence[c.Likelihood]
    ) -> c.BeliefOut:
        """Update the trial's one belief with the observation's likelihood per hypothesis."""
        rows = [c.TrialLikelihood(**r.model_dump()) for r in likelihoods]
        body = c.TrialUpdateIn(lease_token=lease_token, likelihoods=rows)
        return self._leased(trial_id, "belief/update", body, c.TrialUpdateIn, c.BeliefOut)

    def next_trial_action(self, trial_id: int, lease_token: str) -> c.NextActionOut:
        """An identify trial's next action by its own policy on its belief (LeaseLost if lost)."""
        body = {"lease_token": lease_token}
        return self._leased(trial_id, "next-action", body, c.LeaseIn, c.NextActionOut)

    def post_result(self, trial_id: int, lease_token: str, result: c.TrialResultIn) -> c.TrialOut:
        body = c.ResultIn(lease_token=lease_token, result=result)
        return self._leased(trial_id, "result", body, c.ResultIn, c.TrialOut)


def _payload(body: Body | None, into: type[BaseModel] | None) -> object | None:
    """The JSON of a request body: a model's dump, or a mapping validated as `into` first so
    that a script's mistake is caught before it is sent, naming the field."""
    if body is None:
        return None
    # Only the fields the caller set: the service applies its own defaults to the rest.
    if isinstance(body, BaseModel):
        return body.model_dump(mode="json", exclude_unset=True)
    if into is None:
        return dict(body)
    try:
        return into.model_validate(dict(body)).model_dump(mode="json", exclude_unset=True)
    except ValidationError as exc:
        raise InvalidRequest(into.__name__, exc) from None
