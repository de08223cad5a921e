"""What finished experiments leave behind: their figures, summaries and a CSV of every case,
and docs/results.md (sim_worker.experiments.results) with its figures in docs/images."""

from __future__ import annotations

import csv
import json
import os
import platform
from collections.abc import Sequence
from pathlib import Path

from planner.contract.experiments import CaseList, ExperimentList, ExperimentOut
from planner.contract.summaries import ConvergenceSummary, IdentificationSummary, RoaSummary
from planner.enums import ExperimentKind, ExperimentStatus
from sim_worker.errors import InvalidArgument
from sim_worker.experiments.formatting import (
    NA,
    false_convergences,
    num,
    pct,
    verdict,
    violations,
)
from sim_worker.experiments.grasp_report import GRASP_SECTION
from sim_worker.experiments.naming import Experiment, experiment_slug
from sim_worker.experiments.results import (
    OBJECTS_SECTION,
    existing_section,
    identification_section,
    latest_per_slug,
    report_markdown,
    splice_section,
)
from sim_worker.remote.client import ServiceClient

CSV_FIELDS = (
    "case_index", "trial_id", "status", "outcome", "converged", "iterations",
    "final_error_xy_cm", "params", "funnels",
)  # fmt: skip


def write_cases_csv(client: ServiceClient, e: Experiment, path: Path) -> Path:
    cases = CaseList.model_validate(client.get_experiment_cases(e.id)).items
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        writer.writeheader()
        for c in cases:
            row = c.model_dump(mode="json", include=set(CSV_FIELDS))
            row["params"] = json.dumps(c.params, sort_keys=True)
            row["funnels"] = json.dumps([fn.model_dump(mode="json") for fn in c.funnels])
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
    for name in e.plots:
        path = out / f"{slug}-{name}.png"
        path.write_bytes(client.get_experiment_plot(e.id, name))
        saved.append(path)
    summary_path = out / f"{slug}-summary.json"
    summary_path.write_text(json.dumps(e.model_dump(mode="json"), indent=1, sort_keys=True))
    saved.append(summary_path)
    saved.append(write_cases_csv(client, e, out / f"{slug}-cases.csv"))
    return saved


def _decision(v: float | None) -> str:
    return NA if v is None else f"{v:.3g} ms"


def describe(e: Experiment) -> str:
    """One experiment's figures in a line or two, for the terminal."""
    s = e.summary
    if e.kind == ExperimentKind.IDENTIFICATION:
        policies = s.policies if isinstance(s, IdentificationSummary) else {}
        parts = [
            f"{policy}: accuracy {pct(ps.accuracy)}, mean actions "
            f"{num(ps.mean_actions, digits=2)}, median decision {_decision(ps.median_decision_ms)}"
            for policy, ps in policies.items()
        ]
        targets = s.targets if isinstance(s, IdentificationSummary) else []
        verdicts = "; ".join(f"{t.target}: {verdict(t.met)}" for t in targets)
        return f"experiment {e.id} {experiment_slug(e)}: " + " | ".join(parts) + f"\n{verdicts}"
    if isinstance(s, RoaSummary):
        bound = ">= " if s.radius_saturated else ""
        return (
            f"experiment {e.id} {experiment_slug(e)}: region of attraction radius "
            f"{bound}{100 * s.radius_m:.2f} cm ({s.converged_cases} of "
            f"{s.cases} cells converged, {s.dead_cases} dead, "
            f"{s.excluded_cases or 0} start not reachable; false convergences "
            f"{false_convergences(s)}, certificate violations {violations(s)}); "
            f"{s.write_back or ''}"
        )
    if isinstance(s, ConvergenceSummary):
        return (
            f"experiment {e.id} {experiment_slug(e)} (false convergences "
            f"{false_convergences(s)}, certificate violations {violations(s)}):\n"
            f"{s.table1_markdown}"
        )
    return f"experiment {e.id} {experiment_slug(e)}: no summary"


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


def get_experiment(client: ServiceClient, experiment_id: int) -> ExperimentOut:
    return ExperimentOut.model_validate(client.get_experiment(experiment_id))


def finished_experiments(client: ServiceClient) -> list[ExperimentOut]:
    items: list[ExperimentOut] = []
    while True:
        page = ExperimentList.model_validate(client.list_experiments(limit=500, offset=len(items)))
        items += page.items
        if len(items) >= page.total or not page.items:
            break
    return [get_experiment(client, e.id) for e in items if e.status == ExperimentStatus.DONE]


def download_figures(
    client: ServiceClient, experiments: Sequence[Experiment], image_dir: Path
) -> dict[int, list[str]]:
    """Each experiment's plots (the latest of each slug) as image_dir/<slug>-<plot>.png, by
    experiment id."""
    image_dir.mkdir(parents=True, exist_ok=True)
    images: dict[int, list[str]] = {}
    for e in latest_per_slug(experiments):
        for name in e.plots:
            path = image_dir / f"{experiment_slug(e)}-{name}.png"
            path.write_bytes(client.get_experiment_plot(e.id, name))
            images.setdefault(e.id, []).append(str(path))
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
        if not any(e.kind == ExperimentKind.IDENTIFICATION for e in experiments):
            # The identification experiment runs on its own service: keep its last section.
            text = splice_section(text, existing_section(old))
        # So do the object library's targets (`atg-worker object-targets --docs`) and the grasp
        # experiment's (`atg-worker experiment grasp --docs`, its own service).
        text = splice_section(text, existing_section(old, OBJECTS_SECTION), OBJECTS_SECTION)
        text = splice_section(text, existing_section(old, GRASP_SECTION), GRASP_SECTION)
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
    experiments = [
        e for e in finished_experiments(client) if e.kind == ExperimentKind.IDENTIFICATION
    ]
    images = download_figures(client, experiments, docs / "images")
    path = docs / "results.md"
    before = path.read_text() if path.exists() else "# Results\n"
    section = identification_section(experiments, images, command, wall_s, notes)
    path.write_text(splice_section(before, section))
    return path
