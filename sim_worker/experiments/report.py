"""What finished experiments leave behind: their figures, summaries and a CSV of every case,
and docs/results.md (sim_worker.experiments.results) with its figures in docs/images."""

from __future__ import annotations

import csv
import json
import os
import platform
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from sim_worker.errors import InvalidArgument
from sim_worker.experiments.naming import Experiment, experiment_slug
from sim_worker.experiments.results import (
    OBJECTS_SECTION,
    existing_section,
    false_convergences,
    identification_section,
    latest_per_slug,
    report_markdown,
    splice_section,
    violations,
)
from sim_worker.remote.client import ServiceClient

JsonDict = dict[str, Any]

CSV_FIELDS = (
    "case_index", "trial_id", "status", "outcome", "converged", "iterations",
    "final_error_xy_cm", "params", "funnels",
)  # fmt: skip


def write_cases_csv(client: ServiceClient, e: Experiment, path: Path) -> Path:
    cases = client.get_experiment_cases(int(e["id"]))["items"]
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        writer.writeheader()
        for c in cases:
            row = {k: c.get(k) for k in CSV_FIELDS}
            row["params"] = json.dumps(c["params"], sort_keys=True)
            row["funnels"] = json.dumps(c["funnels"])
            writer.writerow(row)
    return path


def download(client: ServiceClient, e: Experiment, out: Path) -> list[Path]:
    """The experiment's plots, its summary (JSON) and a CSV of every case, into `out`."""
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InvalidArgument("--out", str(out), f"a writable directory ({exc})") from exc
    slug = experiment_slug(e)
    saved = []
    for name in e["plots"]:
        path = out / f"{slug}-{name}.png"
        path.write_bytes(client.get_experiment_plot(int(e["id"]), name))
        saved.append(path)
    summary_path = out / f"{slug}-summary.json"
    summary_path.write_text(json.dumps(e, indent=1, sort_keys=True))
    saved.append(summary_path)
    saved.append(write_cases_csv(client, e, out / f"{slug}-cases.csv"))
    return saved


def describe(e: Experiment) -> str:
    s = e.get("summary") or {}
    if e["kind"] == "identification":
        parts = []
        for policy, ps in s.get("policies", {}).items():
            acc = ps.get("accuracy")
            mean = ps.get("mean_actions")
            ms = ps.get("median_decision_ms")
            parts.append(
                f"{policy}: accuracy {'n/a' if acc is None else f'{100 * acc:.1f}%'}, mean "
                f"actions {'n/a' if mean is None else f'{mean:.2f}'}, median decision "
                f"{'n/a' if ms is None else f'{ms:.3g} ms'}"
            )
        words = {None: "not measured", True: "met", False: "MISSED"}
        verdicts = "; ".join(f"{t['target']}: {words[t['met']]}" for t in s.get("targets", []))
        return f"experiment {e['id']} {experiment_slug(e)}: " + " | ".join(parts) + f"\n{verdicts}"
    if e["kind"] == "roa":
        bound = ">= " if s.get("radius_saturated") else ""
        return (
            f"experiment {e['id']} {experiment_slug(e)}: region of attraction radius "
            f"{bound}{100 * s.get('radius_m', 0.0):.2f} cm ({s.get('converged_cases')} of "
            f"{s.get('cases')} cells converged, {s.get('dead_cases')} dead, "
            f"{s.get('excluded_cases', 0)} start not reachable; false convergences "
            f"{false_convergences(s)}, certificate violations {violations(s)}); "
            f"{s.get('write_back', '')}"
        )
    return (
        f"experiment {e['id']} {experiment_slug(e)} (false convergences "
        f"{false_convergences(s)}, certificate violations {violations(s)}):\n"
        f"{s.get('table1_markdown', '')}"
    )


def machine() -> dict[str, str]:
    import cv2
    import mujoco

    cpu = platform.processor() or "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "nproc": str(os.cpu_count()),
        "cpu": cpu,
        "mujoco": str(mujoco.__version__),
        "opencv": str(cv2.__version__),
        "python": platform.python_version(),
    }


def finished_experiments(client: ServiceClient) -> list[JsonDict]:
    items: list[JsonDict] = []
    offset = 0
    while True:
        page = client.list_experiments(limit=500, offset=offset)
        items += page["items"]
        offset += len(page["items"])
        if offset >= page["total"] or not page["items"]:
            break
    return [client.get_experiment(int(e["id"])) for e in items if e["status"] == "done"]


def download_figures(
    client: ServiceClient, experiments: Sequence[Experiment], image_dir: Path
) -> dict[int, list[str]]:
    """Each experiment's plots (the latest of each slug) as image_dir/<slug>-<plot>.png, by
    experiment id."""
    image_dir.mkdir(parents=True, exist_ok=True)
    images: dict[int, list[str]] = {}
    for e in latest_per_slug(experiments):
        for name in e["plots"]:
            path = image_dir / f"{experiment_slug(e)}-{name}.png"
            path.write_bytes(client.get_experiment_plot(int(e["id"]), name))
            images.setdefault(int(e["id"]), []).append(str(path))
    return images


def write_report(
    client: ServiceClient,
    docs: Path,
    command: str,
    wall_s: float | None = None,
    notes: Sequence[str] = (),
    profiles: Sequence[str] = (),
) -> Path:
    """Download every finished experiment's figures into docs/images (the profile in each file
    name) and write docs/results.md."""
    experiments = finished_experiments(client)
    images = download_figures(client, experiments, docs / "images")
    path = docs / "results.md"
    text = report_markdown(experiments, images, command, machine(), wall_s, notes, profiles)
    if path.exists():
        old = path.read_text()
        if not any(e["kind"] == "identification" for e in experiments):
            # The identification experiment runs on its own service: keep its last section.
            text = splice_section(text, existing_section(old))
        # So do the object library's targets (`atg-worker object-targets --docs`).
        text = splice_section(text, existing_section(old, OBJECTS_SECTION), OBJECTS_SECTION)
    path.write_text(text)
    return path


def write_identification_report(
    client: ServiceClient,
    docs: Path,
    command: str,
    wall_s: float | None = None,
    notes: Sequence[str] = (),
) -> Path:
    """Download the finished identification experiments' figures into docs/images and replace
    (or add) the identification section of docs/results.md, leaving the rest as it is."""
    experiments = [e for e in finished_experiments(client) if e["kind"] == "identification"]
    images = download_figures(client, experiments, docs / "images")
    path = docs / "results.md"
    before = path.read_text() if path.exists() else "# Results\n"
    section = identification_section(experiments, images, command, wall_s, notes)
    path.write_text(splice_section(before, section))
    return path
