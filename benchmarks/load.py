"""Load benchmark: concurrent clients against one real uvicorn process on loopback.

    python -m benchmarks.load [--duration-s 60] [--clients 64] [--soak-s 0]

One `atg-service serve` process over a temporary SQLite file holds the screwdriver model and one
belief per client. --clients asyncio clients (one keep-alive HTTP/1.1 connection each, in one
process) loop over a mix of requests: POST /models/{id}/plan (40 %), POST /beliefs/{id}/update
with likelihoods (a write transaction, 30 %) and GET /models/{id} (30 %). The clients speak
HTTP/1.1 over asyncio streams themselves (KeepAlive below): httpx costs about a millisecond of
CPU per request, and the load generator shares the machine's two cores with the service. Every
response is read in full and its status checked.

Two phases. First --max-rps-s of closed loop (each client sends its next request when the last
one is answered): the maximum throughput. Then --duration-s paced at --rate-rps in total (open
loop, latency counted from each request's scheduled time): the latency at that rate. (With 64
closed-loop clients Little's law ties the two: mean latency = 64 / throughput, so p99 <= 100 ms
at 64 clients would need well over 640 rps; a latency target is met at a given rate.) With
--soak-s S the paced phase lasts S seconds instead and the service's resident memory (VmRSS) is
reported at its start and end.

Prints one JSON line per phase, the summary last:
{"rps", "p50_ms", "p99_ms", "errors", "requests", "clients", "duration_s", "by_kind", ...}.
Targets: rps >= 300 with p99_ms <= 100 and errors == 0 (exit status 1 when errors > 0).
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import json
import os
import random
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import httpx
import numpy as np

from planner.contract import SCREWDRIVER_EXAMPLE

MIX = (("plan", 0.4), ("belief_update", 0.3), ("model_read", 0.3))
ASPECTS = ("tool-in-view", "hand-beside-tool", "pregrasp")
PLAN_BODIES = (
    {"goal": "pregrasp", "structure": "funnel-slide-funnel", "start": "tool-in-view"},
    {"goal": "pregrasp", "structure": "slide-slide", "start": "tool-in-view"},
    {"goal": "hand-beside-tool", "structure": "funnel-slide-funnel", "start": "tool-in-view"},
    {
        "goal": "pregrasp",
        "structure": "funnel-slide-funnel",
        "belief": {"tool-in-view": 0.5, "hand-beside-tool": 0.3, "pregrasp": 0.2},
    },
)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def start_service(
    db_url: str, log: Path, env_extra: dict[str, str] | None = None
) -> tuple[subprocess.Popen[bytes], str]:
    """`atg-service serve` (one uvicorn process) on a free loopback port, once /healthz answers;
    env_extra: ATG_ settings for it (the caller's own ATG_ variables are left out)."""
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("ATG_")} | (env_extra or {})
    cmd = [sys.executable, "-m", "service.cli", "serve", "--host", "127.0.0.1"]
    with log.open("wb") as out:
        proc = subprocess.Popen(
            [*cmd, "--port", str(port), "--database-url", db_url, "--log-level", "warning"],
            stdout=out,
            stderr=subprocess.STDOUT,
            env=env,
        )
    url = f"http://127.0.0.1:{port}"
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"the service exited with {proc.returncode}: {log.read_text()}")
        try:
            if httpx.get(f"{url}/healthz", timeout=1).status_code == 200:
                return proc, url
        except httpx.TransportError:
            pass
        time.sleep(0.1)
    proc.kill()
    raise RuntimeError(f"the service did not answer on {url}: {log.read_text()}")


def rss_mb(pid: int) -> float:
    """Resident set size of a process, MiB (Linux /proc)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"no VmRSS for pid {pid}")


class HttpError(Exception):
    """A broken or malformed exchange on a KeepAlive connection."""


class KeepAlive:
    """One persistent HTTP/1.1 connection to the service: a request at a time, bodies as JSON.

    Reads each response whole (Content-Length or chunked) and reconnects when the service closes
    the connection. Just enough HTTP for this benchmark; seeding and health checks use httpx.
    """

    def __init__(self, url: str, timeout_s: float) -> None:
        parts = urlsplit(url)
        self.host = parts.hostname or "127.0.0.1"
        self.port = parts.port or 80
        self.timeout_s = timeout_s
        self._head = f"Host: {self.host}:{self.port}\r\nAccept: application/json\r\n"
        self._streams: tuple[asyncio.StreamReader, asyncio.StreamWriter] | None = None

    async def request(self, method: str, path: str, body: Any = None) -> tuple[int, bytes]:
        """(status, body) of one exchange; HttpError, OSError or TimeoutError when it fails."""
        async with asyncio.timeout(self.timeout_s):
            try:
                return await self._exchange(method, path, body)
            except BaseException:
                await self.close()  # a half-read response must not leak into the next request
                raise

    async def _exchange(self, method: str, path: str, body: Any) -> tuple[int, bytes]:
        if self._streams is None:
            self._streams = await asyncio.open_connection(self.host, self.port)
        reader, writer = self._streams
        payload = b"" if body is None else json.dumps(body).encode()
        head = f"{method} {path} HTTP/1.1\r\n{self._head}"
        if body is not None:
            head += f"Content-Type: application/json\r\nContent-Length: {len(payload)}\r\n"
        writer.write(head.encode("latin-1") + b"\r\n" + payload)
        try:
            raw = await reader.readuntil(b"\r\n\r\n")
        except asyncio.IncompleteReadError as exc:
            raise HttpError("the service closed the connection") from exc
        lines = raw.decode("latin-1").split("\r\n")
        status_line = lines[0].split(" ", 2)
        if len(status_line) < 2 or not status_line[0].startswith("HTTP/1."):
            raise HttpError(f"not an HTTP/1.x status line: {lines[0]!r}")
        status = int(status_line[1])
        headers: dict[str, str] = {}
        for line in lines[1:]:
            if line:
                name, _, value = line.partition(":")
                headers[name.strip().lower()] = value.strip()
        if "content-length" in headers:
            data = await reader.readexactly(int(headers["content-length"]))
        elif headers.get("transfer-encoding", "").lower() == "chunked":
            data = await self._chunked(reader)
        elif status in (204, 304) or 100 <= status < 200:
            data = b""
        else:
            raise HttpError(f"a {status} response without a length")
        if headers.get("connection", "").lower() == "close":
            await self.close()
        return status, data

    @staticmethod
    async def _chunked(reader: asyncio.StreamReader) -> bytes:
        chunks: list[bytes] = []
        while True:
            size = int((await reader.readuntil(b"\r\n")).split(b";")[0], 16)
            if size == 0:
                await reader.readuntil(b"\r\n")  # no trailers from uvicorn: the final CRLF
                return b"".join(chunks)
            chunks.append(await reader.readexactly(size))
            await reader.readexactly(2)

    async def close(self) -> None:
        if self._streams is not None:
            writer = self._streams[1]
            self._streams = None
            writer.close()
            with contextlib.suppress(OSError):
                await writer.wait_closed()


@dataclass
class Tally:
    latencies_s: dict[str, list[float]] = field(default_factory=lambda: {k: [] for k, _ in MIX})
    errors: dict[str, int] = field(default_factory=dict)
    error_examples: list[str] = field(default_factory=list)

    def error(self, what: str) -> None:
        self.errors[what] = self.errors.get(what, 0) + 1
        if len(self.error_examples) < 5:
            self.error_examples.append(what)


async def one_client(
    url: str,
    model_id: int,
    belief_id: int,
    seed: int,
    stop_at: float,
    tally: Tally,
    interval_s: float = 0.0,
) -> None:
    """Loop until stop_at. interval_s > 0 paces the client (open loop): requests are scheduled
    every interval_s and latency counts from the scheduled time, so a stalled service is not
    hidden by clients that slow down with it (no coordinated omission)."""
    rng = random.Random(seed)
    next_at = time.perf_counter() + rng.uniform(0.0, interval_s)
    kinds = [k for k, _ in MIX]
    weights = [w for _, w in MIX]
    http = KeepAlive(url, timeout_s=30.0)
    try:
        while time.monotonic() < stop_at:
            kind = rng.choices(kinds, weights)[0]
            if kind == "plan":
                method, path = "POST", f"/models/{model_id}/plan"
                body: Any = rng.choice(PLAN_BODIES)
            elif kind == "belief_update":
                method, path = "POST", f"/beliefs/{belief_id}/update"
                body = {
                    "likelihoods": [
                        {"model_id": model_id, "aspect": a, "likelihood": rng.uniform(0.2, 1.0)}
                        for a in ASPECTS
                    ]
                }
            else:
                method, path, body = "GET", f"/models/{model_id}", None
            if interval_s > 0.0:
                delay = next_at - time.perf_counter()
                if delay > 0.0:
                    await asyncio.sleep(delay)
                t0 = next_at
                next_at += interval_s
            else:
                t0 = time.perf_counter()
            try:
                status, data = await http.request(method, path, body)
                elapsed = time.perf_counter() - t0
                if status != 200:  # every request of the mix answers 200 when it succeeds
                    text = data[:120].decode(errors="replace")
                    tally.error(f"{kind}: {status} {text}")
                    continue
            except (HttpError, OSError, TimeoutError, ValueError) as exc:
                tally.error(f"{kind}: {type(exc).__name__}: {exc}")
                continue
            tally.latencies_s[kind].append(elapsed)
    finally:
        await http.close()


async def drive(
    url: str,
    model_id: int,
    belief_ids: Sequence[int],
    duration_s: float,
    seed: int,
    rate_rps: float = 0.0,
) -> Tally:
    """All clients at once; rate_rps > 0 spreads that total rate over them (open loop)."""
    tally = Tally()
    stop_at = time.monotonic() + duration_s
    interval_s = len(belief_ids) / rate_rps if rate_rps > 0 else 0.0
    await asyncio.gather(
        *(
            one_client(url, model_id, b, seed + i, stop_at, tally, interval_s)
            for i, b in enumerate(belief_ids)
        )
    )
    return tally


def summarise(tally: Tally, duration_s: float, clients: int) -> dict[str, Any]:
    every = np.concatenate([np.asarray(v, float) for v in tally.latencies_s.values()])
    n_err = sum(tally.errors.values())

    def ms(values: np.ndarray, q: float) -> float | None:
        return round(float(np.quantile(values, q)) * 1000.0, 2) if values.size else None

    by_kind = {
        k: {
            "requests": len(v),
            "p50_ms": ms(np.asarray(v, float), 0.5),
            "p99_ms": ms(np.asarray(v, float), 0.99),
        }
        for k, v in tally.latencies_s.items()
    }
    return {
        "rps": round((every.size + n_err) / duration_s, 1),
        "p50_ms": ms(every, 0.5),
        "p99_ms": ms(every, 0.99),
        "max_ms": ms(every, 1.0),
        "errors": n_err,
        "requests": int(every.size + n_err),
        "clients": clients,
        "duration_s": duration_s,
        "by_kind": by_kind,
        "error_examples": tally.error_examples,
    }


def seed_service(url: str, clients: int, name: str = "screwdriver") -> tuple[int, list[int]]:
    with httpx.Client(base_url=url, timeout=30) as http:
        r = http.post("/models", json={**SCREWDRIVER_EXAMPLE, "name": name})
        r.raise_for_status()
        model_id = int(r.json()["id"])
        beliefs = []
        for _ in range(clients):
            b = http.post("/beliefs", json={"models": [model_id]})
            b.raise_for_status()
            beliefs.append(int(b.json()["id"]))
    return model_id, beliefs


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.load", description=__doc__)
    parser.add_argument("--duration-s", type=float, default=60.0, help="measured run, s")
    parser.add_argument("--clients", type=int, default=64, help="concurrent clients")
    parser.add_argument("--warmup-s", type=float, default=3.0, help="unmeasured warm-up, s")
    parser.add_argument(
        "--soak-s",
        type=float,
        default=0.0,
        help="run this long instead and report the service's memory growth (e.g. 600)",
    )
    parser.add_argument(
        "--rate-rps",
        type=float,
        default=320.0,
        help="total request rate the clients are paced to (open loop); 0: as fast as they can",
    )
    parser.add_argument(
        "--max-rps-s",
        type=float,
        default=10.0,
        help="length of the closed-loop phase that measures the maximum throughput, s (0: skip)",
    )
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if args.clients < 1 or args.duration_s <= 0 or args.soak_s < 0:
        parser.error("--clients >= 1, --duration-s > 0 and --soak-s >= 0")

    with tempfile.TemporaryDirectory(prefix="atg-load-") as tmp:
        db_url = f"sqlite:///{Path(tmp) / 'atg.db'}"
        proc, url = start_service(db_url, Path(tmp) / "service.log")
        try:
            model_id, beliefs = seed_service(url, args.clients)
            if args.warmup_s > 0:
                asyncio.run(drive(url, model_id, beliefs, args.warmup_s, args.seed + 10_000))
            closed: dict[str, Any] | None = None
            if args.max_rps_s > 0:
                t0 = time.monotonic()
                tally = asyncio.run(drive(url, model_id, beliefs, args.max_rps_s, args.seed + 1))
                closed = summarise(tally, time.monotonic() - t0, args.clients)
                closed.update(phase="closed-loop (max throughput)")
                print(json.dumps(closed), flush=True)
            measured_s = args.soak_s or args.duration_s
            rss_start = rss_mb(proc.pid)
            t0 = time.monotonic()
            tally = asyncio.run(
                drive(url, model_id, beliefs, measured_s, args.seed, rate_rps=args.rate_rps)
            )
            wall_s = time.monotonic() - t0
            rss_end = rss_mb(proc.pid)
            if proc.poll() is not None:
                raise RuntimeError("the service died during the run")
            log = (Path(tmp) / "service.log").read_text(errors="replace")
        finally:
            proc.terminate()
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
    summary = summarise(tally, wall_s, args.clients)
    summary.update(
        benchmark="load",
        phase=f"open loop at {args.rate_rps:g} rps" if args.rate_rps > 0 else "closed loop",
        offered_rps=args.rate_rps or None,
        max_rps=closed["rps"] if closed else None,
        max_rps_p99_ms=closed["p99_ms"] if closed else None,
        mix={k: w for k, w in MIX},
        rss_start_mb=round(rss_start, 1),
        rss_end_mb=round(rss_end, 1),
        rss_growth_mb=round(rss_end - rss_start, 1),
        soak=bool(args.soak_s),
        service_log_errors=sum(1 for line in log.splitlines() if "Traceback" in line),
        targets={"rps": 300, "p99_ms": 100, "errors": 0},
    )
    print(json.dumps(summary), flush=True)
    return 1 if summary["errors"] or summary["service_log_errors"] else 0


if __name__ == "__main__":
    sys.exit(main())
