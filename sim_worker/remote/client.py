"""HTTP client for the atg service (docs/contract.md). The worker never opens the database.

Connection failures are retried with exponential backoff up to `retry_s` seconds in total, so a
worker survives a service restart; HTTP error statuses are not retried (they are answers).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import httpx

from sim_worker.errors import LeaseLost, ServiceRejected, ServiceUnavailable

JsonDict = dict[str, Any]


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

    # -- health and models --------------------------------------------------------------------

    def health(self) -> JsonDict:
        return self._json("GET", "/healthz")

    def create_model(self, body: Mapping[str, Any]) -> JsonDict:
        return self._json("POST", "/models", json=body)

    def get_model(self, model_id: int) -> JsonDict:
        return self._json("GET", f"/models/{model_id}")

    def delete_model(self, model_id: int) -> None:
        self.request("DELETE", f"/models/{model_id}")

    def put_observation(self, model_id: int, aspect: str, body: Mapping[str, Any]) -> JsonDict:
        return self._json("PUT", f"/models/{model_id}/aspects/{aspect}/observation", json=body)

    def get_observation(self, model_id: int, aspect: str) -> JsonDict:
        return self._json("GET", f"/models/{model_id}/aspects/{aspect}/observation")

    def get_jacobian(self, model_id: int, aspect: str) -> JsonDict | None:
        """The aspect's memorised visuomotor Jacobian, or None when none has been learned yet."""
        path = f"/models/{model_id}/aspects/{aspect}/jacobian"
        response = self.request("GET", path, ok=(200, 404))
        if response.status_code == 404:
            return None
        body = response.json()
        return body if isinstance(body, dict) else None

    def put_jacobian(self, model_id: int, aspect: str, body: Mapping[str, Any]) -> JsonDict:
        return self._json("PUT", f"/models/{model_id}/aspects/{aspect}/jacobian", json=body)

    def put_calibration(self, model_id: int, aspect: str, body: Mapping[str, Any]) -> JsonDict:
        """Store the aspect's calibration (J_v, static keypoints, ε) measured at build time."""
        return self._json("PUT", f"/models/{model_id}/aspects/{aspect}/calibration", json=body)

    def get_calibration(self, model_id: int, aspect: str) -> JsonDict | None:
        """The aspect's stored calibration, or None when none is stored (404)."""
        path = f"/models/{model_id}/aspects/{aspect}/calibration"
        response = self.request("GET", path, ok=(200, 404))
        if response.status_code == 404:
            return None
        body = response.json()
        if not isinstance(body, dict):
            raise ServiceRejected("GET", path, response.status_code, "expected a JSON object")
        return body

    def plan(self, model_id: int, goal: str, structure: str, start: str | None = None) -> JsonDict:
        body = {"goal": goal, "structure": structure, "start": start}
        return self._json("POST", f"/models/{model_id}/plan", json=body)

    # -- beliefs ------------------------------------------------------------------------------

    def create_belief(
        self, model_ids: list[int], prior: Sequence[Mapping[str, Any]] | None = None
    ) -> JsonDict:
        return self._json(
            "POST",
            "/beliefs",
            json={"models": model_ids, "prior": list(prior) if prior is not None else None},
        )

    def predict(self, belief_id: int, action: str, slip: float = 0.0) -> JsonDict:
        body = {"action": action, "slip": slip}
        return self._json("POST", f"/beliefs/{belief_id}/predict", json=body)

    def update_likelihoods(
        self, belief_id: int, likelihoods: Sequence[Mapping[str, Any]]
    ) -> JsonDict:
        body = {"likelihoods": list(likelihoods)}
        return self._json("POST", f"/beliefs/{belief_id}/update", json=body)

    def get_belief(self, belief_id: int) -> JsonDict:
        return self._json("GET", f"/beliefs/{belief_id}")

    def belief_history(self, belief_id: int) -> JsonDict:
        """`{"belief_id", "steps": [...]}`: every create, predict and update of the belief."""
        return self._json("GET", f"/beliefs/{belief_id}/history")

    def next_action(self, belief_id: int, body: Mapping[str, Any] | None = None) -> JsonDict:
        """The action the belief's policy chooses (`policy`, `horizon`, `seed`, ... in `body`)."""
        return self._json("POST", f"/beliefs/{belief_id}/next-action", json=dict(body or {}))

    # -- experiments ----------------------------------------------------------------------------

    def create_experiment(self, body: Mapping[str, Any]) -> JsonDict:
        return self._json("POST", "/experiments", json=dict(body))

    def get_experiment(self, experiment_id: int) -> JsonDict:
        return self._json("GET", f"/experiments/{experiment_id}")

    def list_experiments(self, limit: int = 50, offset: int = 0) -> JsonDict:
        """One page of experiments: `{"items": [Experiment], "total"}`."""
        return self._json("GET", "/experiments", params={"limit": limit, "offset": offset})

    def get_experiment_cases(self, experiment_id: int) -> JsonDict:
        """`{"items": [case], "total"}`: every case of the experiment with its trial's outcome."""
        return self._json("GET", f"/experiments/{experiment_id}/cases")

    def get_experiment_plot(self, experiment_id: int, name: str) -> bytes:
        """One of the experiment's figures (PNG bytes), by its name in `plots`."""
        return self.request("GET", f"/experiments/{experiment_id}/plots/{name}.png").content

    # -- trials and the worker protocol -------------------------------------------------------

    def create_trial(self, body: Mapping[str, Any]) -> JsonDict:
        return self._json("POST", "/trials", json=body)

    def get_trial(self, trial_id: int) -> JsonDict:
        return self._json("GET", f"/trials/{trial_id}")

    def get_trial_image(self, trial_id: int, name: str) -> bytes:
        """A picture a trial's result carried (PNG bytes), by its name in `result.images`."""
        return self.request("GET", f"/trials/{trial_id}/images/{name}.png").content

    def claim(self, worker_id: str, lease_s: float) -> JsonDict | None:
        """A leased trial with its token, or None when nothing is queued."""
        body = {"worker_id": worker_id, "lease_s": lease_s}
        response = self.request("POST", "/workers/claim", json=body, ok=(200, 204))
        if response.status_code == 204:
            return None
        claimed = response.json()
        return claimed if isinstance(claimed, dict) else None

    def _leased(self, trial_id: int, what: str, body: Mapping[str, Any]) -> JsonDict:
        try:
            return self._json("POST", f"/trials/{trial_id}/{what}", json=body)
        except ServiceRejected as exc:
            if exc.status == 409:
                raise LeaseLost(trial_id, exc.detail) from exc
            raise

    def heartbeat(self, trial_id: int, lease_token: str) -> JsonDict:
        return self._leased(trial_id, "heartbeat", {"lease_token": lease_token})

    def release(self, trial_id: int, lease_token: str) -> JsonDict:
        return self._leased(trial_id, "release", {"lease_token": lease_token})

    def predict_trial_belief(
        self, trial_id: int, lease_token: str, action: str, slip: float = 0.0
    ) -> JsonDict:
        """Predict the trial's one belief through an executed action (LeaseLost once lost), with
        the probability `slip` of landing in an aspect its edges do not name."""
        body = {"lease_token": lease_token, "action": action, "slip": slip}
        return self._leased(trial_id, "belief/predict", body)

    def update_trial_belief(
        self, trial_id: int, lease_token: str, likelihoods: Sequence[Mapping[str, Any]]
    ) -> JsonDict:
        """Update the trial's one belief with `[{"model_id", "aspect", "likelihood"}]`."""
        body = {"lease_token": lease_token, "likelihoods": list(likelihoods)}
        return self._leased(trial_id, "belief/update", body)

    def next_trial_action(self, trial_id: int, lease_token: str) -> JsonDict:
        """An identify trial's next action by its own policy on its belief (LeaseLost if lost)."""
        return self._leased(trial_id, "next-action", {"lease_token": lease_token})

    def post_result(self, trial_id: int, lease_token: str, result: Mapping[str, Any]) -> JsonDict:
        body = {"lease_token": lease_token, "result": result}
        return self._leased(trial_id, "result", body)
