"""`atg-worker experiment`: submit, wait, download, report over real HTTP; the report rendered
from synthetic summaries (both noise profiles, targets met and missed); the new flags parsed;
and (slow) a 2x2 grid through a real worker process in MuJoCo."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import threading
import time
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import httpx
import pytest

from planner.contract.experiments import ConvergenceParams, ExperimentOut, Progress
from planner.contract.summaries import ConvergenceSummary, RoaSummary, Table1Row
from sim_worker.cli.main import main
from tests.conftest import LiveServer
from tests.service.factories import observation, screwdriver

ASPECTS = ("tool-in-view", "hand-beside-tool", "pregrasp")


def _model(http: httpx.Client) -> int:
    mid = int(http.post("/models", json=screwdriver()).json()["id"])
    for a in ASPECTS:
        assert http.put(f"/models/{mid}/aspects/{a}/observation", json=observation()).is_success
    return mid


def _finish_all(http: httpx.Client) -> None:
    """Play the worker: every queued trial converges in 10 iterations except x > 0."""
    while True:
        r = http.post("/workers/claim", json={"worker_id": "fake", "lease_s": 30})
        if r.status_code == 204:
            return
        claimed = r.json()
        trial = claimed["trial"]
        converged = trial["noise"]["start_offset_m"][0] <= 0.0
        step: dict[str, Any] = {
            "index": 0,
            "kind": "funnel",
            "action": "servo",
            "aspect": trial["goal"],
            "converged": converged,
            "iterations": 10 if converged else 200,
            "error_xy_cm": 0.2,
            "most_likely_aspect": None,
            "records": [],
        }
        result: dict[str, Any] = {
            "outcome": "succeeded" if converged else "failed",
            "reason": None,
            "final_error_xy_cm": 0.2,
            "steps": [step],
            "edge_outcomes": [],
            "jacobians": {},
            "images": {},
        }
        body = {"lease_token": claimed["lease_token"], "result": result}
        assert http.post(f"/trials/{trial['id']}/result", json=body).is_success


def test_experiment_roa_submits_waits_and_writes_figures_csv_and_the_report(
    live_server: LiveServer, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with httpx.Client(base_url=live_server.url, timeout=10) as http:
        mid = _model(http)
        code = main(
            ["experiment", "roa", "--service", live_server.url, "--model", str(mid),
             "--aspect", "hand-beside-tool", "--noise", "relative", "--grid-size", "3",
             "--half-range-m", "0.01", "--no-wait", "--quiet"]
        )  # fmt: skip
        assert code == 0
        assert "experiment 1: 9 cases queued" in capsys.readouterr().out
        _finish_all(http)
    code = main(
        ["experiment", "roa", "--service", live_server.url, "--model", str(mid), "--aspect",
         "pregrasp", "--noise", "object", "--grid-size", "2", "--half-range-m", "0.004",
         "--quiet", "--no-wait"]
    )  # fmt: skip
    assert code == 0
    with httpx.Client(base_url=live_server.url, timeout=10) as http:
        _finish_all(http)
    docs = tmp_path / "docs"
    assert main(["experiment", "report", "--service", live_server.url, "--docs", str(docs)]) == 0
    text = (docs / "results.md").read_text()
    row = (
        "| hand-beside-tool | relative | probe-gn | realistic | 3x3 | 1.0 cm | 1000 | 6/9 "
        "(0 dead, 0 start not reachable) "
    )
    assert row in text
    assert "0.50 cm" in text  # the failed column x = +1 cm: 1 cm - half a cell
    image = docs / "images" / "roa-hand-beside-tool-relative-probe-gn-realistic-3x3-1cm-heatmap.png"
    assert image.exists()
    assert "MuJoCo" in text and "OpenCV" in text


def test_experiment_roa_downloads_figures_and_a_csv_of_every_case(
    live_server: LiveServer, tmp_path: Path
) -> None:
    with httpx.Client(base_url=live_server.url, timeout=10) as http:
        mid = _model(http)
        # The CLI waits in a child process while this test plays the worker.
        env = {**os.environ, "MUJOCO_GL": "egl"}
        child = subprocess.Popen(
            [sys.executable, "-m", "sim_worker.cli.main", "experiment", "roa", "--service",
             live_server.url, "--model", str(mid), "--aspect", "hand-beside-tool", "--noise",
             "relative", "--grid-size", "2", "--half-range-m", "0.01", "--quiet", "--out",
             str(tmp_path)],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        )  # fmt: skip
        while http.get("/experiments").json()["total"] == 0:
            assert child.poll() is None, child.communicate()[0]
        _finish_all(http)
        output = child.communicate(timeout=60)[0].decode()
    assert child.returncode == 0, output
    # x = +1 cm fails; the origin cell (nearest 0 on a 2x2 grid) is (-1, -1) cm: sqrt(2) - 1 cm.
    assert (
        "region of attraction radius 0.41 cm (2 of 4 cells converged, 0 dead, 0 start not "
        "reachable;"
    ) in output
    with (
        tmp_path / "roa-hand-beside-tool-relative-probe-gn-realistic-2x2-1cm-cases.csv"
    ).open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4
    assert {r["converged"] for r in rows} == {"True", "False"}
    for name in ("heatmap", "surface"):
        png = tmp_path / f"roa-hand-beside-tool-relative-probe-gn-realistic-2x2-1cm-{name}.png"
        assert png.read_bytes().startswith(b"\x89PNG")


def test_an_unknown_aspect_is_reported_in_one_line_naming_the_choices(
    live_server: LiveServer, capsys: pytest.CaptureFixture[str]
) -> None:
    with httpx.Client(base_url=live_server.url, timeout=10) as http:
        mid = _model(http)
    code = main(["experiment", "roa", "--service", live_server.url, "--model", str(mid),
                 "--aspect", "elbow", "--noise", "relative", "--quiet"])  # fmt: skip
    assert code == 2
    err = capsys.readouterr().err
    assert "elbow" in err and "hand-beside-tool" in err and "pregrasp" in err


@pytest.mark.slow
@pytest.mark.sim
def test_a_2x2_grid_runs_through_a_real_worker_and_writes_the_radius_back(
    live_server: LiveServer, tmp_path: Path
) -> None:
    env = {**os.environ, "MUJOCO_GL": "egl"}
    exe = Path(sys.executable).with_name("atg-worker")
    built = subprocess.run(
        [str(exe), "demo-build", "--service", live_server.url, "--out", str(tmp_path / "a"),
         "--noise-profile", "ideal"],
        env=env, capture_output=True, text=True, check=True,
    )  # fmt: skip
    mid = int(built.stdout.strip().splitlines()[-1])
    with httpx.Client(base_url=live_server.url, timeout=10) as http:
        body = {
            "kind": "roa",
            "model_id": mid,
            "params": {"aspect": "pregrasp", "noise": "relative", "grid_size": 2,
                       "half_range_m": 0.003, "max_iterations": 150},
            "servo_mode": "probe-gn",
        }  # fmt: skip
        e = http.post("/experiments", json=body).json()
        subprocess.run(
            [str(exe), "run", "--service", live_server.url, "--exit-when-idle", "--out",
             str(tmp_path / "w")],
            env=env, check=True, timeout=600,
        )  # fmt: skip
        done = http.get(f"/experiments/{e['id']}").json()
        assert done["status"] == "done" and done["progress"]["done"] == 4
        s = done["summary"]
        assert s["cases"] == 4 and sum(map(sum, s["converged"])) == s["converged_cases"]
        model = http.get(f"/models/{mid}").json()
        radius = {a["name"]: a["roa_radius_m"] for a in model["aspects"]}["pregrasp"]
        if s["radius_m"] > 0:
            assert radius == pytest.approx(s["radius_m"]) == done["written_roa_radius_m"]
        else:
            assert radius == 0.005 and done["written_roa_radius_m"] is None
        assert http.get(f"/experiments/{e['id']}/plots/heatmap.png").is_success


def test_half_ranges_apply_per_aspect_and_noise_and_bad_ones_name_the_choices() -> None:
    from planner import ServoMode
    from sim_worker.cli.experiment_args import parse_half_ranges
    from sim_worker.errors import InvalidArgument
    from sim_worker.experiments.submit import experiment_bodies

    halves = parse_half_ranges(["hand-beside-tool=0.12", "hand-beside-tool/object=0.05"])
    bodies = experiment_bodies(1, ServoMode.PROBE_GN, 17, 200, 1000, roa=True, half_ranges_m=halves)
    by_grid = {
        (b.params["aspect"], b.params["noise"]): b.params.get("half_range_m")
        for b in bodies
        if b.kind == "roa"
    }
    assert by_grid == {
        ("hand-beside-tool", "relative"): 0.12,
        ("hand-beside-tool", "object"): 0.05,
        ("pregrasp", "relative"): None,  # the service's default
        ("pregrasp", "object"): None,
        ("hand-beside-tool", "post-slide"): 0.12,  # per aspect: every noise kind
        ("pregrasp", "post-slide"): None,
    }
    assert parse_half_ranges(["pregrasp/post-slide=0.03"]) == {"pregrasp/post-slide": 0.03}
    for bad in ("gripper=0.1", "pregrasp/wind=0.1", "pregrasp=-1", "pregrasp", "pregrasp=x"):
        with pytest.raises(
            InvalidArgument, match=r"ASPECT\[/NOISE\]=METRES .*relative, object, post-slide"
        ):
            parse_half_ranges([bad])


# --- the report from synthetic summaries, and the flags ------------------------------------------

INFO = {"nproc": "2", "cpu": "test cpu", "mujoco": "4.0.1", "opencv": "5.1.0", "python": "3.11"}


def _roa(
    id_: int,
    aspect: str,
    noise: str,
    profile: str,
    accurate_radius_m: float,
    false_rate: float | None,
    converged: int,
    written_m: float | None = None,
) -> dict[str, Any]:
    grid = [[0] * 11 for _ in range(11)]
    summary = RoaSummary(
        grid_size=11, axis_m=[0.012 * (k - 5) for k in range(11)], cell_spacing_m=0.012,
        iterations=[[None] * 11 for _ in range(11)], converged=grid, connected=grid,
        final_error_xy_cm=[[None] * 11 for _ in range(11)], connected_cases=converged,
        cases=121, converged_cases=converged, dead_cases=0,
        mean_iterations_converged=30.0, mean_final_error_converged_cm=0.3,
        radius_m=accurate_radius_m + 0.01, radius_saturated=False,
        accurate_radius_m=accurate_radius_m, accurate_radius_saturated=False,
        accuracy_tolerance_cm=1.0, accurate_cases=converged,
        false_convergences=0 if false_rate is None else round(false_rate * converged),
        funnels_converged=converged, false_convergence_rate=false_rate,
        certificate_violations=0, funnels_started_inside_roa=9,
        certificate_violation_rate=0.0, max_excursion_cm=1.4,
        max_end_beyond_start_cm=0.3, max_end_beyond_start_tool_still_cm=0.2,
        funnels_moved_tool=2, max_tool_displacement_cm=0.25,
        tool_out_of_stand_trials=0, noise_profile=profile,
    )  # fmt: skip
    params = {
        "aspect": aspect, "noise": noise, "grid_size": 11, "half_range_m": 0.06,
        "max_iterations": 200, "noise_profile": profile, "previous_roa_radius_m": 0.015,
        "cell_spacing_m": 0.012,
    }  # fmt: skip
    return _done(id_, "roa", params, summary, ["heatmap", "surface"], written_m)


def _done(
    id_: int, kind: str, params: dict[str, Any], summary: Any, plots: list[str],
    written_m: float | None = None,
) -> ExperimentOut:  # fmt: skip
    """A finished experiment as GET /experiments/{id} returns it."""
    at = datetime(2026, 12, 1, tzinfo=UTC)
    return ExperimentOut(
        id=id_, model_id=1, kind=kind, servo_mode="probe-gn", seed=0, params=params,
        status="done", progress=Progress(total=1, queued=0, leased=0, done=1, dead=0, finished=1),
        summary=summary, written_roa_radius_m=written_m, plots=plots, created_at=at,
        updated_at=at, completed_at=at,
    )  # fmt: skip


def _convergence(
    id_: int, profile: str, pregrasp: float, fsf_cm: float, reduction_pct: float
) -> dict[str, Any]:
    def row(cm: float, paper: tuple[float, float]) -> Table1Row:
        return Table1Row(
            complete_cm=cm, converged_cm=cm, complete_cases=72, converged_cases=72,
            paper_complete_cm=paper[0], paper_converged_cm=paper[1],
        )  # fmt: skip

    summary = ConvergenceSummary(
        cases=72, trials=144, dead_trials=0,
        convergence_rate={"hand-beside-tool": 1.0, "pregrasp": pregrasp},
        paper_convergence_rate={"hand-beside-tool": 1.0, "pregrasp": 0.875},
        converged_case_indices=[], cases_detail=[], failed_cases=[], table1_markdown="",
        table1={
            "slide-slide": row(1.37, (2.24, 2.06)),
            "funnel-slide-funnel": row(fsf_cm, (0.99, 0.75)),
        },
        reduction_pct=reduction_pct, reduction_converged_pct=reduction_pct,
        paper_reduction_pct=55.8,
        false_convergences=0, funnels_converged=0, false_convergence_rate=None,
        certificate_violations=1, funnels_started_inside_roa=140,
        certificate_violation_rate=1 / 140, max_excursion_cm=2.6,
        max_end_beyond_start_cm=-0.1, max_end_beyond_start_tool_still_cm=-0.2,
        funnels_moved_tool=3, max_tool_displacement_cm=0.8,
        tool_out_of_stand_trials=1,
        slide_slide_error_cm=1.37, injected_noise_cm=1.2, noise_profile=profile,
    )  # fmt: skip
    params = {
        **ConvergenceParams(max_iterations=1000, noise_profile=profile).model_dump(mode="json"),
        "slide_actions": ["slide-to-beside", "slide-to-pregrasp"],
        "funnel_aspects": ["hand-beside-tool", "pregrasp"],
    }
    return _done(id_, "convergence", params, summary, ["scatter"])


def _experiments() -> list[ExperimentOut]:
    return [
        _convergence(1, "ideal", 1.0, 0.17, 87.6),
        _convergence(2, "realistic", 0.903, 0.41, 70.1),
        _roa(3, "hand-beside-tool", "relative", "ideal", 0.0931, 0.0, 200, 0.0931),
        _roa(4, "hand-beside-tool", "relative", "realistic", 0.055, 0.01, 100),
        _roa(5, "hand-beside-tool", "post-slide", "realistic", 0.034, 0.0, 90, 0.034),
        _roa(6, "pregrasp", "relative", "realistic", 0.006, 0.0, 50, 0.006),
        _roa(7, "pregrasp", "object", "realistic", 0.012, None, 0),
    ]


def _report(experiments: list[ExperimentOut]) -> str:
    from sim_worker.experiments.results import report_markdown

    return report_markdown(
        experiments, {}, "make experiments", INFO, 60.0, (), ("ideal", "realistic")
    )


def test_the_report_shows_both_profiles_side_by_side_with_the_uncertain_world_figures() -> None:
    text = _report(_experiments())
    assert "MuJoCo 4.0.1" in text and "OpenCV 5.1.0" in text and "`make experiments`" in text
    assert "| | ideal | realistic | paper |" in text
    assert (
        '| Table 1: "slide-funnel-slide-funnel", complete test set | 0.17 cm (n=72) '
        "| 0.41 cm (n=72) | 0.99 cm |"
    ) in text
    assert "| converged to pregrasp (funnel-slide-funnel) | 100.0% | 90.3% | 87.5% |" in text
    assert "| certificate violations | 0.7% (1 of 140) | 0.7% (1 of 140) | - |" in text
    assert "| max excursion | 2.60 cm | 2.60 cm | - |" in text
    assert "| tools out of stand (trials) | 1 of 144 | 1 of 144 | - |" in text
    assert "| 1.37 cm vs 1.20 cm | 1.37 cm vs 1.20 cm |" in text  # slide-slide vs injected
    # Region-of-attraction rows: ideal and realistic adjacent, post-slide after relative.
    beside = [line for line in text.splitlines() if line.startswith("| hand-beside-tool |")]
    assert [line.split(" | ")[1:4] for line in beside[:3]] == [
        ["relative", "probe-gn", "ideal"],
        ["relative", "probe-gn", "realistic"],
        ["post-slide", "probe-gn", "realistic"],
    ]
    assert (
        "| hand-beside-tool | relative | probe-gn | realistic | 1.0% (1 of 100) | 0.0% (0 of 9) "
        "| 1.50 cm | 1.40 cm | 0.30 cm | 0.20 cm | 2 | 0.25 cm | 0 of 121 |"
    ) in text
    assert "| max end beyond start (final - start 3-D error) | -0.10 cm | -0.10 cm | - |" in text
    assert (
        "| max end beyond start, funnels that moved the tool at most 0.1 cm | -0.20 cm | -0.20 cm "
        "| - |"
    ) in text
    assert "| funnels that moved the tool more than 0.1 cm | 3 | 3 | - |" in text


def _excursion_target(experiments: list[ExperimentOut]) -> str:
    text = _report(experiments)
    targets = text.split("## Targets (realistic profile, probe-gn)")[1].split("\n## ")[0]
    (line,) = [t for t in targets.splitlines() if "beyond its start error" in t]
    return line


def test_the_excursion_target_is_read_from_the_funnels_end_beyond_their_start() -> None:
    experiments = _experiments()
    line = _excursion_target(experiments)
    assert "the worst funnel ended 0.30 cm beyond its start error" in line
    assert "max excursion 2.60 cm" in line and line.endswith("(met)")
    # over the realistic probe-gn experiments: four roa ones (2 each) and one convergence one (3)
    assert "with the tool still (it moved at most 0.1 cm during the funnel) 0.20 cm" in line
    assert "; 11 funnels moved the tool more;" in line
    # One that knocked the tool far: the verdict stays over every funnel, the tool-still figure
    # shows what the funnels that did not move it did.
    from sim_worker.experiments.naming import experiment_slug

    experiments[3].summary.max_end_beyond_start_cm = 84638.0  # type: ignore[union-attr]
    experiments[4].summary.max_end_beyond_start_tool_still_cm = 1.88  # type: ignore[union-attr]
    line = _excursion_target(experiments)
    assert "the worst funnel ended 84638.00 cm beyond its start error" in line
    assert f"during the funnel) 1.88 cm, {experiment_slug(experiments[4])};" in line
    assert line.endswith("(MISSED)")
    experiments[3].summary.max_end_beyond_start_cm = 3.2  # type: ignore[union-attr]
    assert _excursion_target(experiments).endswith("(MISSED)")
    # results from before the split say nothing of it
    for e in experiments:
        e.summary.max_end_beyond_start_tool_still_cm = None  # type: ignore[union-attr]
        e.summary.funnels_moved_tool = None  # type: ignore[union-attr]
    assert "tool still" not in _excursion_target(experiments)
    # results without the figure: the max excursion bounds it, and above 3 cm shows nothing
    for e in experiments:
        e.summary.max_end_beyond_start_cm = None  # type: ignore[union-attr]
    experiments[3].summary.max_excursion_cm = 4.0  # type: ignore[union-attr]
    worst = f"max excursion 4.00 cm, {experiment_slug(experiments[3])} (NOT SHOWN by this bound)"
    assert _excursion_target(experiments).endswith(worst)


def test_the_report_says_which_targets_are_met_and_which_missed() -> None:
    text = _report(_experiments())
    targets = text.split("## Targets (realistic profile, probe-gn)")[1].split("\n## ")[0]
    # 90.3 % into pregrasp is under the 95 % target: said plainly.
    assert "- 72-case test: >= 95% converge into pregrasp: 90.3% (MISSED)" in targets
    assert "complete set): 0.41 cm (met)" in targets
    assert "below slide-slide: 70.1% (met)" in targets
    # The written-back radius: post-slide for hand-beside-tool, relative for pregrasp (0.6 cm).
    assert (
        "hand-beside-tool >= 3.0 cm (2x the paper's), the radius written back: 3.40 cm "
        "(accurate radius of the post-slide grid; relative grid: 5.50 cm) (met)"
    ) in targets
    assert (
        "pregrasp >= 1.0 cm" in targets
        and "0.60 cm (accurate radius of the relative grid) (MISSED)" in targets
    )
    assert "false convergences <= 2% in every experiment: worst 1.0% (1 of 100)" in targets
    assert "n/a in 2 (nothing to count) (met)" in targets
    assert "benchmarks.roa" in targets and "not measured" in targets


def test_a_rate_with_nothing_to_count_prints_n_a_never_zero() -> None:
    from sim_worker.experiments.results import rate_text

    assert rate_text(None, 0, 0) == "n/a (0 of 0)"
    assert rate_text(None, None, None) == "n/a"
    assert rate_text(0.0, 0, 50) == "0.0% (0 of 50)"
    text = _report(_experiments())
    object_row = next(
        line for line in text.splitlines() if "| pregrasp | object |" in line and "0 of 121" in line
    )
    assert "| n/a (0 of 0) |" in object_row and "| 0.0% (0 of 0) |" not in object_row
    assert "| false convergences | n/a (0 of 0) | n/a (0 of 0) | - |" in text


def test_a_written_radius_of_one_grid_spacing_meets_its_target_despite_rounding() -> None:
    # the pregrasp post-slide radius a 7x7 grid of ±6 cm wrote back (2 cm less half a cell)
    radius_m = 0.009999999999999997
    experiments = [e for e in _experiments() if e.id != 6]
    experiments.append(_roa(6, "pregrasp", "post-slide", "realistic", radius_m, 0.0, 50, radius_m))
    targets = _report(experiments).split("## Targets (realistic profile, probe-gn)")[1]
    assert "pregrasp >= 1.0 cm" in targets
    assert "1.00 cm (accurate radius of the post-slide grid) (met)" in targets


def test_targets_without_a_realistic_run_are_not_measured_never_met() -> None:
    ideal_only = [e for e in _experiments() if e.params["noise_profile"] == "ideal"]
    text = _report(ideal_only)
    targets = text.split("## Targets (realistic profile, probe-gn)")[1].split("\n## ")[0]
    assert "(met)" not in targets and "(MISSED)" not in targets
    assert targets.count("not measured") >= 6


def test_an_experiment_without_a_profile_is_the_api_default_ideal_and_slugs_name_the_profile() -> (
    None
):
    from sim_worker.experiments.naming import experiment_profile, experiment_slug

    old = _roa(9, "pregrasp", "relative", "ideal", 0.01, 0.0, 10)
    del old.params["noise_profile"]
    old.summary.noise_profile = None  # type: ignore[union-attr]
    assert experiment_profile(old) == "ideal"
    assert experiment_slug(old) == "roa-pregrasp-relative-probe-gn-ideal-11x11-6cm"
    assert experiment_slug(_convergence(2, "realistic", 1.0, 0.2, 80.0)) == (
        "convergence-probe-gn-realistic"
    )


def _args(*argv: str) -> Any:
    from sim_worker.cli.main import build_parser

    return build_parser().parse_args(list(argv))


def test_noise_profile_flags_default_to_realistic_and_reach_params() -> None:
    from planner import ServoMode
    from sim_worker.experiments.submit import convergence_body, roa_body

    roa = _args("experiment", "roa", "--service", "http://x", "--model", "1",
                "--aspect", "pregrasp", "--noise", "post-slide")  # fmt: skip
    assert roa.noise_profile == "realistic" and roa.noise == "post-slide"
    conv = _args("experiment", "convergence", "--service", "http://x", "--model", "1",
                 "--noise-profile", "ideal")  # fmt: skip
    assert conv.noise_profile == "ideal"
    body = roa_body(1, "pregrasp", "post-slide", 11, 200, noise_profile=roa.noise_profile)
    assert body.params["noise_profile"] == "realistic"
    body = convergence_body(1, 1000, 0, ServoMode.PROBE_GN, conv.noise_profile)
    assert body.params == {"max_iterations": 1000, "noise_profile": "ideal"}
    assert _args("experiment", "all").profiles == "ideal,realistic"


def test_an_unknown_noise_profile_is_refused_naming_the_valid_ones(
    capsys: pytest.CaptureFixture[str],
) -> None:
    with pytest.raises(SystemExit) as exc:
        _args("experiment", "roa", "--service", "http://x", "--model", "1", "--aspect",
              "pregrasp", "--noise", "relative", "--noise-profile", "noisy")  # fmt: skip
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "--noise-profile" in err and "'noisy'" in err and "ideal" in err and "realistic" in err
    # `experiment all --profiles` is checked before anything starts.
    assert main(["experiment", "all", "--profiles", "ideal,noisy", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--profiles: got 'noisy'; expected a comma-separated list of ideal, realistic" in err
    assert main(["experiment", "all", "--profiles", ",", "--quiet"]) == 2
    assert "--profiles" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _args("experiment", "all", "--realistic-grid-size", "0")
    assert "--realistic-grid-size" in capsys.readouterr().err


def test_every_profile_gets_every_experiment_and_the_smaller_grids_where_asked() -> None:
    from planner import ServoMode
    from sim_worker.cli.experiment_args import grid_sizes_for
    from sim_worker.experiments.submit import experiment_bodies

    assert grid_sizes_for("ideal", 11, 9) == {"post-slide": 9}
    assert grid_sizes_for("realistic", 11, 9) == {"relative": 11, "object": 11, "post-slide": 9}
    bodies = [
        b
        for profile in ("ideal", "realistic")
        for b in experiment_bodies(
            1,
            ServoMode.PROBE_GN,
            17,
            200,
            1000,
            roa=True,
            noise_profile=profile,
            grid_sizes=grid_sizes_for(profile, 11, 9),
        )
    ]
    sizes = {
        (b.params["noise_profile"], b.params["aspect"], b.params["noise"]): b.params["grid_size"]
        for b in bodies
        if b.kind == "roa"
    }
    assert len(sizes) == 12  # 2 profiles x 2 aspects x 3 noise kinds
    assert sizes[("ideal", "pregrasp", "relative")] == 17
    assert sizes[("ideal", "pregrasp", "post-slide")] == 9
    assert sizes[("realistic", "hand-beside-tool", "object")] == 11
    conv = [b.params["noise_profile"] for b in bodies if b.kind == "convergence"]
    assert conv == ["ideal", "realistic"]


def test_probe_gn_convergence_waits_for_the_grids_and_claims_go_relative_post_slide_object() -> (
    None
):
    from planner import ServoMode
    from sim_worker.experiments.submit import claim_priority, experiment_bodies, submit_phases

    bodies = experiment_bodies(1, ServoMode.PROBE_GN, 3, 10, 10, roa=True) + experiment_bodies(
        2, ServoMode.PAPER, 3, 10, 10, roa=True, noise_kinds=("relative",)
    )
    first, then = submit_phases(bodies)
    assert [(b.kind, b.servo_mode) for b in then] == [("convergence", "probe-gn")]
    assert ("convergence", "paper") in [(b.kind, b.servo_mode) for b in first]
    order = [b.params.get("noise", b.kind) for b in sorted(first, key=claim_priority)]
    # Both models' relative grids (2 + 2), then probe-gn's post-slide and object grids.
    assert order == ["convergence"] + ["relative"] * 4 + ["post-slide"] * 2 + ["object"] * 2
    # Without grids nothing waits.
    assert submit_phases([b for b in bodies if b.kind == "convergence"])[1] == []


def test_the_report_notes_state_the_smaller_grids_and_the_claim_order() -> None:
    from planner import ServoMode
    from sim_worker.cli.experiment import _all_notes

    args = _args("experiment", "all", "--realistic-grid-size", "11", "--post-slide-grid-size", "9")
    notes = _all_notes(args, [ServoMode.PROBE_GN, ServoMode.PAPER], ["ideal", "realistic"])
    assert (
        "17x17 (ideal relative and object), 11x11 (every realistic grid), 9x9 (post-slide"
        in (notes[0])
    )
    assert "--realistic-grid-size 17 --post-slide-grid-size 17" in notes[0]
    assert "after every grid has finished" in notes[1]
    assert notes[2].startswith("paper mode: funnel iteration cap 300")


# --- identification (issue 14) ----------------------------------------------------------------

ID_OBJECTS = ("awl", "screwdriver")


def _identify_worker(url: str, trials: int) -> None:
    """Play the worker: claim identify trials and finish each with one action, favouring the true
    object's model (hand-made results: a test fixture, not a measurement)."""
    finished = 0
    with httpx.Client(base_url=url, timeout=10) as http:
        names = {int(m["id"]): m["name"] for m in http.get("/models").json()["items"]}
        while finished < trials:
            r = http.post("/workers/claim", json={"worker_id": "fake", "lease_s": 30})
            if r.status_code == 204:
                time.sleep(0.2)
                continue
            claimed = r.json()
            trial, token = claimed["trial"], claimed["lease_token"]
            favoured = next(m for m in trial["models"] if names[m] == trial["scene_object"])
            rows = [
                {"model_id": m, "aspect": a, "likelihood": 0.9 if m == favoured else 0.1}
                for m in trial["models"]
                for a in ASPECTS
            ]
            tid = trial["id"]
            for step in ("update", "predict", "update"):
                body: dict[str, Any] = {"lease_token": token}
                body.update({"likelihoods": rows} if step == "update" else {"action": "servo"})
                assert http.post(f"/trials/{tid}/belief/{step}", json=body).is_success
            action = {"action": "servo", "model_entropy_bits": 0.1, "decision_ms": 1.5}
            result = {
                "outcome": "succeeded",
                "identification": {
                    "actions": [action],
                    "identified_model_id": favoured,
                    "stop_reason": "entropy",
                },
            }
            r = http.post(f"/trials/{tid}/result", json={"lease_token": token, "result": result})
            assert r.is_success, r.text
            finished += 1


def test_experiment_identification_waits_and_writes_its_own_section_of_the_report(
    live_server: LiveServer, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with httpx.Client(base_url=live_server.url, timeout=10) as http:
        for name in ID_OBJECTS:
            assert http.post("/models", json=screwdriver(name)).is_success
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "results.md").write_text("# Results\n\nThe paper's figures stay.\n")
    n_trials = len(ID_OBJECTS) * 2 * 2
    worker = threading.Thread(
        target=_identify_worker, args=(live_server.url, n_trials), daemon=True
    )
    worker.start()
    code = main(
        ["experiment", "identification", "--service", live_server.url, "--seeds-per-object", "2",
         "--policies", "entropy,random", "--docs", str(docs), "--out", str(tmp_path / "out"),
         "--quiet"]
    )  # fmt: skip
    worker.join(timeout=60)
    assert code == 0
    out = capsys.readouterr().out
    assert "entropy: accuracy 100.0%, mean actions 1.00, median decision 1.5 ms" in out
    text = (docs / "results.md").read_text()
    assert text.startswith("# Results\n\nThe paper's figures stay.\n")
    assert "## Identification: active belief over the object library" in text
    assert "| entropy accuracy >= 95% | 100.0% | met |" in text
    # Only entropy and random ran: the POUCT targets are not measured, never met.
    assert "| entropy mean actions <= 1x pouct's, at >= its accuracy | n/a | not measured |" in text
    assert "| entropy mean actions <= 0.7x random's, at >= its accuracy | 1.00x | MISSED |" in text
    for name in ("confusion", "belief"):
        image = docs / "images" / f"identification-identify-realistic-{name}.png"
        assert image.exists() and f"]({'images/' + image.name})" in text
    # A second run replaces the section, and the full report keeps it when the service has none.
    from sim_worker.experiments.results import existing_section, splice_section

    section = existing_section(text)
    again = splice_section(text, section)
    assert again == text and again.count("## Identification") == 1
    assert splice_section("# New results\n", section).count("## Identification") == 1
    assert "The paper's figures stay" not in splice_section("# New\n", section)


def test_bad_identification_flags_name_the_choices(capsys: pytest.CaptureFixture[str]) -> None:
    for flags, expected in (
        (["--policies", "entropy,greedy"], "--policies: got 'greedy'; expected a comma-separated"),
        (["--scene-objects", "teapot"], "--scene-objects: got 'teapot'"),
        (["--models", "1,x"], "--models: got '1,x'; expected a comma-separated list of model ids"),
        (["--trial-kind", "identify,manipulate"], "--trial-kind: got 'manipulate'; expected"),
        ([], "--service"),
    ):
        code = main(["experiment", "identification", "--quiet", *flags])
        assert code == 2, flags
        assert expected in capsys.readouterr().err, flags
    with pytest.raises(SystemExit):
        _args("experiment", "identification", "--seeds-per-object", "0")
    assert "--seeds-per-object" in capsys.readouterr().err


def test_the_identification_body_carries_every_setting() -> None:
    from sim_worker.experiments.submit import body_json, identification_body

    body = identification_body([3, 4], ["awl"], 2, ["pouct"], "ideal", 7, 0.5, 1, "identify", 9)
    assert body_json(body) == {
        "kind": "identification",
        "params": {
            "models": [3, 4], "scene_objects": ["awl"], "seeds_per_object": 2,
            "policies": ["pouct"], "noise_profile": "ideal", "max_actions": 7,
            "stop_entropy_bits": 0.5, "horizon": 1, "trial_kind": "identify",
        },
        "seed": 9,
        "servo_mode": "probe-gn",
    }  # fmt: skip
    assert "models" not in identification_body().params


def test_the_object_library_section_is_replaced_alone_and_kept_by_other_writers(
    tmp_path: Path,
) -> None:
    import argparse

    from sim_worker.cli.objects import write_targets_section
    from sim_worker.experiments.results import OBJECTS_SECTION, existing_section, splice_section

    docs = tmp_path
    (docs / "results.md").write_text("# Results\n\nThe paper's figures stay.\n")
    args = argparse.Namespace(
        build_seed=0, cases=24, noise_profile="realistic", servo_mode="probe-gn"
    )
    write_targets_section(docs, ["| awl | 20/24 (83%) | ... |"], args, 60.0)
    write_targets_section(docs, ["| chisel | 22/24 (92%) | ... |"], args, 60.0)
    text = (docs / "results.md").read_text()
    assert text.count("## Object library") == 1
    assert "| chisel |" in text and "| awl |" not in text
    assert "The paper's figures stay." in text
    section = existing_section(text, OBJECTS_SECTION)
    # A full report rewrites everything else and keeps the section.
    kept = splice_section("# New results\n", section, OBJECTS_SECTION)
    assert "| chisel |" in kept and "The paper's figures stay" not in kept
    # The identification section is another section: splicing one leaves the other.
    assert existing_section(kept) == []


def test_a_bad_experiment_setting_is_refused_before_any_request_naming_the_field() -> None:
    from sim_worker.errors import InvalidArgument
    from sim_worker.experiments.submit import roa_body

    with pytest.raises(InvalidArgument, match=r"^grid_size: got 50; expected .*less than or equal"):
        roa_body(1, "pregrasp", "relative", 50, 200)
    with pytest.raises(InvalidArgument, match=r"^noise: got 'wind'"):
        roa_body(1, "pregrasp", "wind", 11, 200)


def test_an_experiment_parses_its_summary_and_params_as_the_models_of_its_kind() -> None:
    from planner.contract.experiments import ConvergenceParamsOut, RoaParamsOut

    roa, conv = (
        _roa(3, "pregrasp", "relative", "ideal", 0.01, 0.0, 10),
        _convergence(1, "ideal", 1.0, 0.2, 80.0),
    )
    for e, summary, params in (
        (roa, RoaSummary, RoaParamsOut),
        (conv, ConvergenceSummary, ConvergenceParamsOut),
    ):
        wire = e.model_dump(mode="json")
        parsed = ExperimentOut.model_validate(wire)
        assert isinstance(parsed.summary, summary) and isinstance(parsed.resolved, params)
        assert parsed.model_dump(mode="json") == wire  # served as stored
    wire = roa.model_dump(mode="json")
    del wire["summary"]["radius_m"]  # a summary without a key every one has
    with pytest.raises(ValueError, match="radius_m"):
        ExperimentOut.model_validate(wire)
