"""The experiments' figures rendered from a stored summary, as PNG bytes (matplotlib, Agg).

- `heatmap` (Figures 7-9): iterations to convergence per grid cell by colour; cells that did not
  converge within the cap are yellow and crossed; the estimated radius is drawn as a circle.
- `surface` (the funnel of Figures 7-9, right): the same iterations as a 3-D surface.
- `scatter` (Figure 10): the slide noise of every case, coloured by the final X-Y error of the
  slide-funnel-slide-funnel trial; failed cases marked.
- `confusion` (identification): per policy, scene object vs identified object, in trials.
- `belief` (identification): per policy, the belief's probability of the true object after the
  initial observation and each action, one line per case, the mean over cases bold.
"""

from __future__ import annotations

import io
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # after the backend is chosen

from planner.model import Structure

DPI = 110


def _png(fig: Figure) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=DPI, bbox_inches="tight")
    plt.close(fig)
    return buffer.getvalue()


def _grid(summary: Mapping[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(axis_cm (n,), iterations (n, n) with NaN, converged (n, n) bool)."""
    axis_cm = np.asarray(summary["axis_m"], float) * 100.0
    iterations = np.array(
        [[np.nan if v is None else float(v) for v in row] for row in summary["iterations"]]
    )
    converged = np.asarray(summary["converged"], dtype=bool)
    return axis_cm, iterations, converged


def _title(summary: Mapping[str, Any], experiment: Mapping[str, Any]) -> str:
    params = experiment.get("params", {})
    noise = {"relative": "hand-object pose", "object": "object position"}.get(
        str(params.get("noise")), str(params.get("noise"))
    )
    radius = summary["radius_m"] * 100.0
    bound = ">= " if summary.get("radius_saturated") else ""
    accurate = ""
    if "accurate_radius_m" in summary:
        a_bound = ">= " if summary.get("accurate_radius_saturated") else ""
        accurate = (
            f"\naccurate radius (dashed, <= {summary.get('accuracy_tolerance_cm')} cm): "
            f"{a_bound}{summary['accurate_radius_m'] * 100.0:.2f} cm"
        )
    return (
        f"{params.get('aspect')}: noise in the {noise} ({experiment.get('servo_mode')})\n"
        f"region of attraction radius {bound}{radius:.2f} cm{accurate}"
    )


def _edges(axis_cm: np.ndarray) -> np.ndarray:
    if len(axis_cm) == 1:
        return np.array([-0.5, 0.5]) + axis_cm[0]
    h = axis_cm[1] - axis_cm[0]
    return np.concatenate([axis_cm - h / 2.0, [axis_cm[-1] + h / 2.0]])


def heatmap(summary: Mapping[str, Any], experiment: Mapping[str, Any]) -> bytes:
    axis_cm, iterations, converged = _grid(summary)
    fig, ax = plt.subplots(figsize=(5.6, 4.8))
    shown = np.where(converged, iterations, np.nan)
    edges = _edges(axis_cm)
    # Dark blue (fast) to green (slow); yellow is kept for the cells that did not converge.
    cmap = matplotlib.colors.ListedColormap(plt.get_cmap("viridis")(np.linspace(0.0, 0.75, 256)))
    mesh = ax.pcolormesh(edges, edges, shown, cmap=cmap, shading="flat")
    failed = ~converged
    ax.pcolormesh(
        edges,
        edges,
        np.where(failed, 1.0, np.nan),
        cmap=matplotlib.colors.ListedColormap(["#fde725"]),
        shading="flat",
    )
    fy, fx = np.nonzero(failed)
    ax.scatter(axis_cm[fx], axis_cm[fy], marker="x", c="k", s=14, linewidths=0.8)
    if "accurate" in summary:
        wrong = converged & ~np.asarray(summary["accurate"], dtype=bool)
        wy, wx = np.nonzero(wrong)
        tol = summary.get("accuracy_tolerance_cm")
        ax.scatter(
            axis_cm[wx], axis_cm[wy], marker="o", facecolors="none", edgecolors="r", s=30,
            label=f"converged, but > {tol} cm from the pose",
        )  # fmt: skip
        if wrong.any():
            ax.legend(loc="lower left", fontsize=7)
        accurate_cm = summary["accurate_radius_m"] * 100.0
        ax.add_patch(Circle((0.0, 0.0), accurate_cm, fill=False, ec="r", lw=1.0, ls="--"))
    ax.add_patch(Circle((0.0, 0.0), summary["radius_m"] * 100.0, fill=False, ec="r", lw=1.5))
    ax.set_aspect("equal")
    ax.set_xlabel("X offset, cm")
    ax.set_ylabel("Y offset, cm")
    ax.set_title(_title(summary, experiment), fontsize=9)
    fig.colorbar(mesh, ax=ax, label="iterations to converge (yellow x: did not converge)")
    return _png(fig)


def surface(summary: Mapping[str, Any], experiment: Mapping[str, Any]) -> bytes:
    axis_cm, iterations, converged = _grid(summary)
    cap = float(experiment.get("params", {}).get("max_iterations", np.nanmax(iterations)))
    z = np.where(converged, iterations, cap)
    z = np.where(np.isnan(z), cap, z)
    gx, gy = np.meshgrid(axis_cm, axis_cm)
    fig = plt.figure(figsize=(6.0, 4.8))
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(gx, gy, z, cmap="viridis", linewidth=0, antialiased=True)
    ax.set_xlabel("X offset, cm")
    ax.set_ylabel("Y offset, cm")
    ax.set_zlabel("iterations")
    ax.set_title(_title(summary, experiment), fontsize=9)
    return _png(fig)


def scatter(summary: Mapping[str, Any], experiment: Mapping[str, Any]) -> bytes:
    """Left: every case at its total slide noise (slide 1 + slide 2, X-Y), coloured by the final
    error of its funnel-slide-funnel trial, failures crossed. Right: the final error per case of
    both structures (the numbers behind Table 1)."""
    cases = summary.get("cases_detail", [])
    failed = {f["case"] for f in summary.get("failed_cases", [])}
    fsf = sorted((c for c in cases if c["structure"] == Structure.FUNNEL_SLIDE_FUNNEL), key=_case)
    ss = sorted((c for c in cases if c["structure"] == Structure.SLIDE_SLIDE), key=_case)
    fig, (left, right) = plt.subplots(1, 2, figsize=(11.0, 4.6), width_ratios=(1.0, 1.3))
    xy = np.array([np.add(c["slide1_xy_m"], c["slide2_xy_m"]) for c in fsf], float) * 100.0
    xy = xy.reshape(-1, 2)
    err = np.array([_err(c) for c in fsf], float)
    ok = np.array([c["case"] not in failed for c in fsf], dtype=bool)
    vmax = float(np.nanmax(err)) if np.isfinite(err).any() else 1.0
    points = left.scatter(
        xy[ok, 0], xy[ok, 1], c=err[ok], cmap="viridis", vmin=0.0, vmax=vmax, s=36
    )
    left.scatter(xy[~ok, 0], xy[~ok, 1], c=err[~ok], cmap="viridis", vmin=0.0, vmax=vmax, s=36)
    left.scatter(
        xy[~ok, 0], xy[~ok, 1], marker="x", c="r", s=80, linewidths=1.8,
        label=f"did not converge ({int((~ok).sum())})",
    )  # fmt: skip
    left.axhline(0.0, c="0.85", lw=0.5)
    left.axvline(0.0, c="0.85", lw=0.5)
    left.set_aspect("equal")
    left.set_xlabel("total slide noise X (slide 1 + slide 2), cm")
    left.set_ylabel("total slide noise Y, cm")
    left.legend(loc="upper right", fontsize=8)
    fig.colorbar(points, ax=left, label="final X-Y error, funnel-slide-funnel, cm", shrink=0.85)
    for rows, label, marker in (
        (ss, "slide-slide", "s"),
        (fsf, "slide-funnel-slide-funnel", "o"),
    ):
        right.scatter(
            [c["case"] for c in rows], [_err(c) for c in rows], s=14, marker=marker, label=label
        )
    bad = [c for c in fsf if c["case"] in failed]
    right.scatter(
        [c["case"] for c in bad], [_err(c) for c in bad], marker="x", c="r", s=60,
        label="funnel-slide-funnel, did not converge",
    )  # fmt: skip
    right.set_xlabel("case (slide-1 magnitude, slide-2 magnitude, direction)")
    right.set_ylabel("final X-Y error, cm")
    right.legend(fontsize=8)
    rates = ", ".join(
        f"{a} {100 * r:.1f}%" for a, r in summary["convergence_rate"].items() if r is not None
    )
    fig.suptitle(
        f"Figure 10: {len(fsf)} cases, servo mode {experiment.get('servo_mode')}; "
        f"converged: {rates}",
        fontsize=10,
    )
    return _png(fig)


def _case(c: Mapping[str, Any]) -> int:
    return int(c["case"])


def _err(c: Mapping[str, Any]) -> float:
    return np.nan if c["final_error_xy_cm"] is None else float(c["final_error_xy_cm"])


def confusion(summary: Mapping[str, Any], experiment: Mapping[str, Any]) -> bytes:
    policies = summary["policies"]
    fig, axes = plt.subplots(1, len(policies), figsize=(4.4 * len(policies), 4.2), squeeze=False)
    for ax, (policy, s) in zip(axes[0], policies.items(), strict=True):
        c = s["confusion"]
        counts = np.asarray(c["counts"], float).reshape(len(c["rows"]), len(c["columns"]))
        ax.imshow(counts, cmap="Blues", vmin=0.0, vmax=max(1.0, float(counts.max(initial=0.0))))
        for (i, j), n in np.ndenumerate(counts):
            if n:
                ax.text(j, i, f"{int(n)}", ha="center", va="center", fontsize=8)
        ax.set_xticks(range(len(c["columns"])), c["columns"], rotation=45, ha="right", fontsize=8)
        ax.set_yticks(range(len(c["rows"])), c["rows"], fontsize=8)
        ax.set_xlabel("identified object")
        acc = s["accuracy"]
        ax.set_title(
            f"{policy}: accuracy {'n/a' if acc is None else f'{100 * acc:.1f}%'} "
            f"({s['correct']} of {s['cases']})",
            fontsize=9,
        )
    axes[0][0].set_ylabel("object on the stand")
    params = experiment.get("params", {})
    fig.suptitle(
        f"Identification, {params.get('noise_profile')} profile: {len(summary['objects'])} "
        f"candidate objects, {params.get('seeds_per_object')} seeds each",
        fontsize=10,
    )
    return _png(fig)


def _held(p: Sequence[float], n: int) -> list[float]:
    """p padded to n values with its last one (a trial holds its belief after it stopped)."""
    return [*p, *[p[-1]] * (n - len(p))]


def belief(summary: Mapping[str, Any], experiment: Mapping[str, Any]) -> bytes:
    policies = list(summary["policies"])
    fig, axes = plt.subplots(
        1, len(policies), figsize=(4.4 * len(policies), 3.8), squeeze=False, sharey=True
    )
    for ax, policy in zip(axes[0], policies, strict=True):
        traces = [c for c in summary["cases_detail"] if c["policy"] == policy]
        longest = max((len(c["true_object_p"]) for c in traces), default=0)
        for c in traces:
            p = c["true_object_p"]
            ax.plot(range(len(p)), p, color="tab:green" if c["correct"] else "tab:red",
                    alpha=0.35, lw=0.8)  # fmt: skip
        if longest:
            held = np.array(
                [_held(c["true_object_p"], longest) for c in traces if c["true_object_p"]]
            )
            ax.plot(range(longest), held.mean(axis=0), color="k", lw=2.0, label="mean")
            ax.legend(loc="lower right", fontsize=8)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("actions executed")
        ax.set_title(f"{policy} (green: identified right, red: wrong)", fontsize=9)
    axes[0][0].set_ylabel("P(true object)")
    params = experiment.get("params", {})
    fig.suptitle(
        f"Belief over time, {params.get('noise_profile')} profile "
        f"(stop below {params.get('stop_entropy_bits')} bits of model entropy)",
        fontsize=10,
    )
    return _png(fig)


Renderer = Callable[[Mapping[str, Any], Mapping[str, Any]], bytes]
PLOTS: dict[str, dict[str, Renderer]] = {
    "roa": {"heatmap": heatmap, "surface": surface},
    "convergence": {"scatter": scatter},
    "identification": {"confusion": confusion, "belief": belief},
    "grasp": {},  # a table (docs/results.md), no figure
}
