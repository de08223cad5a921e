"""`atg-worker run`: claim trials from the service, execute them in MuJoCo, post results.

At-least-once with idempotent completion (docs/contract.md): a claim gives a lease token; the
Lease thread heartbeats; a lost lease abandons the trial; Ctrl-C gives the lease back; a service
that goes away is waited for with backoff. Each process owns one Scene (one MuJoCo renderer).
"""

from __future__ import annotations

import contextlib
import dataclasses
import multiprocessing
import os
import socket
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from planner.contract import ClaimOut, TrialResultIn
from planner.contract.trials import IDENTIFY_KINDS
from planner.enums import Outcome
from sim_worker.errors import LeaseLost, ServiceRejected, ServiceUnavailable
from sim_worker.remote.client import ServiceClient
from sim_worker.remote.lease import Lease

#: The reason a trial fails with when the service refused the result the worker built for it.
REJECTED = "the service rejected this worker's result: "

if TYPE_CHECKING:
    from sim_worker.trial.execute import TrialExecutor

Log = Callable[[str], None]


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


@dataclass(frozen=True, slots=True)
class WorkerConfig:
    service_url: str
    token: str | None = None
    worker_id: str = ""
    lease_s: float = 60.0
    poll_s: float = 1.0
    max_trials: int | None = None  # stop after this many trials (None: forever)
    exit_when_idle: bool = False  # stop when nothing is queued
    output_dir: str = "atg-output"
    connect_s: float = 30.0  # how long to wait for the service at start before giving up


def default_worker_id() -> str:
    return f"{socket.gethostname()}-{os.getpid()}"


def run_worker(config: WorkerConfig, log: Log = _stderr) -> int:
    """Claim and execute trials until told to stop. Returns how many trials it finished."""
    # Imported here so `atg-worker --help` and the protocol tests do not load MuJoCo.
    from sim_worker.trial.execute import TrialExecutor

    worker_id = config.worker_id or default_worker_id()
    # A service that never answered is a wrong URL: fail within connect_s. Once connected, the
    # worker outlives outages (the claim loop below backs off and retries).
    with ServiceClient(config.service_url, token=config.token, retry_s=config.connect_s) as probe:
        probe.health()
    client = ServiceClient(config.service_url, token=config.token, retry_s=30.0)
    executor = TrialExecutor(client, output_dir=config.output_dir, log=log)
    finished = 0
    backoff_s = config.poll_s
    try:
        while config.max_trials is None or finished < config.max_trials:
            try:
                claimed = client.claim(worker_id, config.lease_s)
            except (ServiceUnavailable, ServiceRejected) as exc:
                if isinstance(exc, ServiceRejected) and exc.status < 500:
                    raise  # a wrong token or URL: an answer, not an outage
                log(f"[{worker_id}] {exc}; retrying in {backoff_s:.0f} s")
                time.sleep(backoff_s)
                backoff_s = min(backoff_s * 2.0, 30.0)
                continue
            backoff_s = config.poll_s
            if claimed is None:
                if config.exit_when_idle:
                    break
                time.sleep(config.poll_s)
                continue
            if _run_one(client, executor, claimed, config, worker_id, log):
                finished += 1
    finally:
        client.close()
    return finished


def _run_one(
    client: ServiceClient,
    executor: TrialExecutor,
    claimed: ClaimOut,
    config: WorkerConfig,
    worker_id: str,
    log: Log,
) -> bool:
    trial_id = claimed.trial.id
    token = claimed.lease_token
    log(f"[{worker_id}] trial {trial_id}: claimed (attempt {claimed.trial.attempts})")
    posted = False
    try:
        with Lease(client, trial_id, token, config.lease_s) as lease:
            result = _execute(executor, claimed, lease)
        if lease.lost.is_set() or result is None:
            log(f"[{worker_id}] trial {trial_id}: abandoned: {lease.lost_reason}")
            return False
        posted = _post_result(client, trial_id, token, result, config, worker_id, log)
        return posted
    except KeyboardInterrupt:
        # Interrupted while running the trial or before its result was accepted: the trial
        # goes back to the queue now rather than when the lease expires.
        if not posted:
            log(f"[{worker_id}] trial {trial_id}: interrupted, giving the lease back")
            try:
                client.release(trial_id, token)
            except (LeaseLost, ServiceUnavailable) as exc:
                log(f"[{worker_id}] trial {trial_id}: release failed: {exc}")
        raise


def _execute(executor: TrialExecutor, claimed: ClaimOut, lease: Lease) -> TrialResultIn | None:
    """The claimed trial's result body; None when the trial was abandoned (a lost lease noticed
    between steps, or the service gone mid-trial: the lease expires and the trial runs again)."""
    from sim_worker.trial.execute import TrialAbandoned  # loaded with the executor already

    # The executor reads the claimed trial as the JSON the service sent, validated above.
    trial = claimed.trial.model_dump(mode="json")
    try:
        if claimed.trial.kind in IDENTIFY_KINDS:
            from sim_worker.trial.identify import execute_identify

            return execute_identify(executor, trial, stop=lease.lost)
        return executor.run(trial, stop=lease.lost)
    except TrialAbandoned as exc:
        if not lease.lost.is_set():
            lease.lost_reason = str(exc)
        return None


def _post_result(
    client: ServiceClient,
    trial_id: int,
    token: str,
    result: TrialResultIn,
    config: WorkerConfig,
    worker_id: str,
    log: Log,
) -> bool:
    """Post the result until the service takes it; whether it did."""
    deadline = time.monotonic() + max(config.lease_s, 60.0)
    while True:
        try:
            client.post_result(trial_id, token, result)
            break
        except LeaseLost as exc:
            log(f"[{worker_id}] trial {trial_id}: result refused: {exc}")
            return False
        except ServiceRejected as exc:
            if exc.status >= 500 and time.monotonic() <= deadline:
                time.sleep(2.0)  # busy (503) or failing: the same result, again, later
                continue
            log(f"[{worker_id}] trial {trial_id}: result rejected: {exc}")
            if result.outcome != Outcome.FAILED or not (result.reason or "").startswith(REJECTED):
                # The service found the result malformed: a worker bug, which running the trial
                # again would repeat. End the trial as failed, with the rejection as its reason.
                from sim_worker.trial.result import failed_body

                result = failed_body(f"{REJECTED}{exc}")
                continue
            # Even the failure was refused: this lease expires, the trial is retried, then dead.
            return False
        except ServiceUnavailable as exc:
            if time.monotonic() > deadline:
                log(f"[{worker_id}] trial {trial_id}: giving up posting the result: {exc}")
                return False
            time.sleep(2.0)
    log(
        f"[{worker_id}] trial {trial_id}: {result.outcome}"
        + (
            f", final X-Y error {result.final_error_xy_cm:.2f} cm"
            if result.final_error_xy_cm is not None
            else ""
        )
        + (f" ({result.reason})" if result.reason else "")
    )
    return True


def _worker_process(config: WorkerConfig, index: int) -> None:
    base = config.worker_id or default_worker_id()
    with contextlib.suppress(KeyboardInterrupt):
        run_worker(dataclasses.replace(config, worker_id=f"{base}-{index}"))


def run_workers(config: WorkerConfig, workers: int) -> int:
    """Run `workers` processes, each with its own Scene and renderer (spawned, not forked)."""
    if workers == 1:
        return run_worker(config)
    context = multiprocessing.get_context("spawn")
    processes = [
        context.Process(target=_worker_process, args=(config, i), daemon=False)
        for i in range(workers)
    ]
    for p in processes:
        p.start()
    try:
        for p in processes:
            p.join()
    except KeyboardInterrupt:
        for p in processes:
            p.join(timeout=10.0)
    return sum(1 for p in processes if p.exitcode == 0)
