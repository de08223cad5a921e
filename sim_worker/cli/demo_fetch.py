"""The demo's Fetch part: the screwdriver's model for the Fetch, built by running its grasp
sequence once (decision 0046) with its funnel's pregrasp aspect built for the `realistic`
profile (decision 0049), and one grasp trial through the service under that profile: slide to
pregrasp, the funnel into it, grasp, lift 10 cm, hold 3 s, place, each decided by the robot's
own sensing, then judged by ground truth for the report."""

from __future__ import annotations

from pathlib import Path

from planner import ActionKind, Structure
from planner.contract import TrialIn, TrialOut
from planner.enums import ProfileName, TrialKind
from sim_worker.remote.client import ServiceClient

FETCH_OBJECT = "screwdriver"
FETCH_SEED = 1


def _build_fetch_model(client: ServiceClient, out_dir: Path) -> int:
    """Build and post the screwdriver's Fetch model; its aspect images go to out_dir/fetch."""
    from planner.noise_profile import REALISTIC
    from planner.objects import load_object
    from sim_worker.robots import load_robot
    from sim_worker.trial.demonstration import post_demonstration, save_aspect_images
    from sim_worker.trial.fetch_demonstration import build_fetch_demonstration

    obj, robot = load_object(FETCH_OBJECT), load_robot("fetch")
    demo = build_fetch_demonstration(
        obj, robot, name=f"{FETCH_OBJECT}-fetch", funnel_profile=REALISTIC
    )
    save_aspect_images(demo, out_dir / "fetch")
    return post_demonstration(client, demo, description="built by atg-worker demo (the Fetch)")


def _print_grasp(trial: TrialOut) -> None:
    result = trial.result
    if result is None or result.grasp is None:
        reason = result.reason if result is not None else trial.status
        print(f"trial {trial.id}: no grasp result ({reason})")
        return
    g, robot = result.grasp, result.grasp.robot_verdict
    print(f"trial {trial.id}: {result.outcome}")
    for step in result.steps:
        funnel = (
            f" ({'converged' if step.converged else 'not converged'} in {step.iterations} "
            "iterations)"
            if step.kind == ActionKind.FUNNEL
            else ""
        )
        print(f"  {step.kind} -> {step.most_likely_aspect}{funnel}")
    print(
        f"  ground truth: grasped {g.grasped}, lifted {g.lift_height_cm:.2f} cm, slip "
        f"{g.slip_cm:.3f} cm, placed {g.placed} ({g.place_tilt_deg:.1f} deg from upright), "
        f"dropped {g.dropped}, grip force {g.max_grip_force_n:.1f} N"
    )
    print(
        f"  the robot's own verdict: grasped {robot.grasped}, lifted {robot.lifted}, "
        f"placed {robot.placed}" + (f" ({robot.reason})" if robot.reason else "")
    )


def queue_fetch_demo(client: ServiceClient, out_dir: Path) -> int:
    """Build the Fetch's screwdriver model and queue one realistic grasp trial; its id."""
    print("\nthe Fetch (gymnasium-robotics' model): its screwdriver model from one grasp sequence")
    model_id = _build_fetch_model(client, out_dir)
    model = client.get_model(model_id)
    print(
        f"model {model_id} '{model.name}' for robot {model.robot.name}: "
        f"{', '.join(a.name for a in model.aspects)}; aspect images: {out_dir / 'fetch'}/"
    )
    trial = client.create_trial(
        TrialIn.model_validate(
            {
                "kind": TrialKind.GRASP,
                "model_id": model_id,
                "start": "tool-in-view",
                "goal": "placed",
                "structure": Structure.FUNNEL_SLIDE_FUNNEL,
                "noise": {"profile": ProfileName.REALISTIC},
                "seed": FETCH_SEED,
            }
        )
    )
    print(f"queued grasp trial {trial.id} (realistic: placement, encoder, camera, sensor noise)")
    return trial.id


def print_fetch_demo(trial: TrialOut) -> None:
    """What the Fetch's robot decided in the grasp trial, beside ground truth."""
    print("\nthe Fetch's grasp trial:")
    _print_grasp(trial)
