"""Real processes for the reliability tests: `atg-service serve` on a fixed loopback port (so it
can be killed and restarted where the workers expect it), `atg-worker run` processes with their
stderr in a file each, and probes that read the SQLite file directly.

Everything is bounded: every wait has a deadline, every process is killed at teardown.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import sqlite3
import subprocess
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

ROOT = Path(__file__).resolve().parents[2]
BIN = Path(sys.executable).parent

# A one-funnel trial from the demonstrated pose: the funnel converges in one iteration (~0.5 s).
QUICK = {
    "start": "hand-beside-tool",
    "goal": "hand-beside-tool",
    "structure": "funnel-slide-funnel",
    "servo_mode": "paper",
}
# The same from a hand displaced by 5 mm with the paper's servo: ~20 iterations, several seconds
# (long enough to be killed in the middle).
SLOW = {**QUICK, "noise": {"start_offset_m": [0.005, 0.0]}}
# The whole plan, slide-funnel-slide-funnel: four steps, so a lost lease is noticed between them.
FULL = {**QUICK, "start": "tool-in-view", "goal": "pregrasp"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def clean_env(extra: dict[str, str] | None = None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("ATG_")}
    env["MUJOCO_GL"] = env.get("MUJOCO_GL", "egl")
    env["PYTHONUNBUFFERED"] = "1"
    env.update(extra or {})
    return env


def wait_until(
    predicate: Callable[[], bool], timeout_s: float, what: str, every_s: float = 0.1
) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(every_s)
    raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}")


@dataclass
class Service:
    """One `atg-service serve` on a fixed port; start() again after kill() to restart it."""

    db_url: str
    log: Path
    port: int = field(default_factory=free_port)
    env: dict[str, str] = field(default_factory=dict)
    process: subprocess.Popen[bytes] | None = None
    starts: int = 0

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout_s: float = 60.0) -> None:
        cmd = [
            str(BIN / "atg-service"),
            "serve",
            "--host",
            "127.0.0.1",
            "--port",
            str(self.port),
            "--database-url",
            self.db_url,
        ]
        with self.log.open("ab") as out:
            out.write(f"--- start {self.starts}\n".encode())
            out.flush()
            self.process = subprocess.Popen(
                cmd, stdout=out, stderr=subprocess.STDOUT, env=clean_env(self.env), cwd=ROOT
            )
        self.starts += 1
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.process.poll() is not None:
                raise RuntimeError(f"atg-service exited {self.process.returncode}: {self.text()}")
            try:
                if httpx.get(f"{self.url}/healthz", timeout=1).status_code == 200:
                    return
            except httpx.TransportError:
                pass
            time.sleep(0.1)
        self.kill()
        raise RuntimeError(f"atg-service did not answer on {self.url}: {self.text()}")

    def kill(self) -> None:
        """kill -9: no shutdown handlers, no checkpoint, whatever was in flight is cut."""
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGKILL)
            self.process.wait(timeout=10)

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill()

    def text(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def client(self, token: str | None = None) -> httpx.Client:
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        return httpx.Client(base_url=self.url, timeout=30, headers=headers)


@dataclass
class Worker:
    """One `atg-worker run` process (a single worker: no child processes)."""

    name: str
    process: subprocess.Popen[bytes]
    log: Path

    def text(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""

    def kill(self) -> None:
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGKILL)
            self.process.wait(timeout=10)

    def wait(self, timeout_s: float) -> int:
        return self.process.wait(timeout=timeout_s)


def start_worker(
    service_url: str,
    log_dir: Path,
    name: str,
    lease_s: float = 30.0,
    exit_when_idle: bool = True,
    extra: Sequence[str] = (),
    env: dict[str, str] | None = None,
) -> Worker:
    log = log_dir / f"{name}.log"
    cmd = [
        str(BIN / "atg-worker"),
        "run",
        "--service",
        service_url,
        "--worker-id",
        name,
        "--lease-s",
        str(lease_s),
        "--out",
        str(log_dir / f"{name}-out"),
        *(["--exit-when-idle"] if exit_when_idle else []),
        *extra,
    ]
    with log.open("wb") as out:
        process = subprocess.Popen(
            cmd, stdout=out, stderr=subprocess.STDOUT, env=clean_env(env), cwd=log_dir
        )
    return Worker(name, process, log)


def stop_all(workers: Sequence[Worker]) -> None:
    for w in workers:
        w.kill()


# --- reading the worker logs ---------------------------------------------------------------
# The worker writes "[ID] trial N: claimed (attempt k)", then the executor "trial N: STRUCTURE
# START -> GOAL" as it starts executing, then "[ID] trial N: succeeded|failed ..." after the
# service accepted the result.

CLAIMED = re.compile(r"^\[(?P<worker>[^\]]+)\] trial (?P<trial>\d+): claimed", re.M)
EXECUTING = re.compile(r"^trial (?P<trial>\d+): (funnel-slide-funnel|slide-slide) ", re.M)
FINISHED = re.compile(r"^\[(?P<worker>[^\]]+)\] trial (?P<trial>\d+): (succeeded|failed)", re.M)


def count(pattern: re.Pattern[str], texts: Sequence[str]) -> Counter[int]:
    return Counter(int(m["trial"]) for t in texts for m in pattern.finditer(t))


def holds(worker: Worker, trial_id: int) -> bool:
    """The worker has claimed the trial and is executing it (and has not finished it)."""
    text = worker.text()
    executing = any(int(m["trial"]) == trial_id for m in EXECUTING.finditer(text))
    finished = any(int(m["trial"]) == trial_id for m in FINISHED.finditer(text))
    return executing and not finished


# --- the database, read directly (the service is the only writer) ---------------------------


def query(db_path: Path, sql: str, params: Sequence[Any] = ()) -> list[tuple[Any, ...]]:
    con = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True, timeout=30)
    try:
        return list(con.execute(sql, params))
    finally:
        con.close()


def trial_rows(db_path: Path) -> dict[int, tuple[str, int, str | None]]:
    """{trial id: (status, attempts, result_sha256)}."""
    rows = query(db_path, "SELECT id, status, attempts, result_sha256 FROM trials ORDER BY id")
    return {r[0]: (r[1], r[2], r[3]) for r in rows}


def jacobian_runs(db_path: Path, model_id: int, aspect: str) -> int:
    """How many accepted results have updated the aspect's memorised J_v (0: none yet)."""
    rows = query(
        db_path,
        "SELECT j.runs FROM jacobians j JOIN aspects a ON a.id = j.aspect_id "
        "WHERE a.model_id = ? AND a.name = ?",
        (model_id, aspect),
    )
    return int(rows[0][0]) if rows else 0


def leased_to(db_path: Path, worker: Worker) -> set[int]:
    """Trials the database shows leased to this worker that its log shows it executing."""
    rows = query(db_path, "SELECT id FROM trials WHERE status = 'leased' AND worker_id = ?",
                 (worker.name,))  # fmt: skip
    text = worker.text()
    started, finished = count(EXECUTING, [text]), count(FINISHED, [text])
    return {int(r[0]) for r in rows if started[int(r[0])] > finished[int(r[0])]}


def post_trials(http: httpx.Client, model_id: int, bodies: Sequence[dict[str, Any]]) -> list[int]:
    ids = []
    for body in bodies:
        r = http.post("/trials", json={"model_id": model_id, **body})
        assert r.status_code == 201, r.text
        ids.append(int(r.json()["id"]))
    return ids


def iter_lines(texts: Sequence[str]) -> Iterator[str]:
    for t in texts:
        yield from t.splitlines()
