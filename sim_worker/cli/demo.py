"""`atg-worker demo` (what `make demo` runs): the main job on one machine, end to end.

It starts the service on embedded SQLite, builds the screwdriver model by demonstration and
posts it over HTTP, prints the certified plan, queues trials under the paper's kinematic noise,
starts a worker process that claims and executes them in MuJoCo, prints each step's outcome and
the final errors, identifies a look-alike on the stand before manipulating it, builds the
screwdriver's model for the Fetch and runs one grasp-lift-hold-place trial on it
(demo_fetch.py), saves the pictures and each trial's head-camera video (trial-<id>.webm), and
stops everything it started.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import TYPE_CHECKING

from planner import ActionKind, ServoMode, Structure
from planner.contract import Noise, PlanOut, TrialIn, TrialOut
from planner.enums import ProfileName, TrialKind
from planner.noise_profile import TOOLS_PROFILE
from planner.paper import PAPER_REDUCTION_PCT, PAPER_TABLE1_CM
from sim_worker.cli.commands import add_noise_profile_flag, add_servo_mode_flag
from sim_worker.cli.demo_fetch import print_fetch_demo, queue_fetch_demo
from sim_worker.cli.robots import add_robot_flag, scene_robot
from sim_worker.errors import SimError
from sim_worker.remote.client import ServiceClient
from sim_worker.remote.local import LocalStack

if TYPE_CHECKING:
    from sim_worker.sim.robot_body import RobotDescription

# The paper's protocol magnitudes (section 5): 0.5-1.5 cm on slide 1, 0.1-0.3 cm on slide 2.
DEMO_NOISE_M = {"slide-to-beside": [0.007, -0.007], "slide-to-pregrasp": [0.002, 0.0]}
DEMO_STRUCTURES = (Structure.FUNNEL_SLIDE_FUNNEL, Structure.SLIDE_SLIDE)


def _print_plan(title: str, plan: PlanOut) -> None:
    print(
        f"\n{title}: {plan.structure} {plan.start} -> {plan.goal}  "
        f"success probability {plan.success_probability:.3f}, "
        f"guaranteed: {plan.guaranteed}"
    )
    for s in plan.steps:
        if s.kind == ActionKind.SLIDE:
            check = "ok" if s.certified else "BROKEN"
            print(
                f"  {s.index}. slide  {s.action:<18} {s.source} -> {s.target}"
                f"  ε_u {s.error_bound_m * 100:.1f} cm vs region of attraction "
                f"{s.target_roa_radius_m * 100:.1f} cm  [{check}]"
            )
        else:
            print(f"  {s.index}. funnel {s.action:<18} into {s.target}")
    for b in plan.broken:
        print(f"  broken step {b.index}: {b.reason}")


def _print_trial(trial: TrialOut) -> None:
    result = trial.result
    print(
        f"\ntrial {trial.id} ({trial.structure}, servo {trial.servo_mode}): "
        f"{trial.status}, {result.outcome if result else '-'}"
    )
    for s in result.steps if result else []:
        err = s.error_xy_cm
        err_text = f", X-Y error {err:.2f} cm" if err is not None else ""
        if s.kind == ActionKind.SLIDE:
            print(
                f"  {s.index}. slide  {s.action:<18} -> filter says {s.most_likely_aspect}"
                f"{err_text}"
            )
        else:
            state = "converged" if s.converged else "did NOT converge"
            print(
                f"  {s.index}. funnel into {s.aspect:<16} {state} in "
                f"{s.iterations} iterations{err_text}"
            )
    final = result.final_error_xy_cm if result else None
    if final is not None:
        print(f"  final hand X-Y error vs the demonstrated pregrasp: {final:.2f} cm")
    if trial.structure == Structure.SLIDE_SLIDE:
        print("  (open loop: no funnel checks the ε-region, so 'succeeded' means only that")
        print("   every slide ran and the filter placed the hand in the planned aspect)")
    _print_ending(trial)


def _print_ending(trial: TrialOut) -> None:
    if trial.result is not None and trial.result.reason:
        print(f"  reason: {trial.result.reason}")
    if trial.dead_reason:
        print(f"  dead: {trial.dead_reason}")


def _save_images(client: ServiceClient, trial: TrialOut, out: Path) -> list[Path]:
    saved: list[Path] = []
    for name in trial.result.images if trial.result else []:
        path = out / f"trial{trial.id}-{name}.png"
        path.write_bytes(client.get_trial_image(trial.id, name))
        saved.append(path)
    return saved


def _save_video(client: ServiceClient, trial: TrialOut, out: Path) -> Path | None:
    """The trial's head-camera video as out/trial-<id>.webm, when its result has one."""
    if trial.result is None or trial.result.video is None:
        return None
    path = out / f"trial-{trial.id}.webm"
    path.write_bytes(client.get_trial_video(trial.id))
    return path


def _run_worker(stack: LocalStack, out_dir: Path, trials: int) -> None:
    """One `atg-worker run` process (its own MuJoCo renderer) until `trials` are done."""
    worker = stack.start(
        "run", "--service", stack.url, "--exit-when-idle", "--max-trials", str(trials),
        "--out", str(out_dir),
    )  # fmt: skip
    code = worker.wait(timeout=600)
    if code != 0:
        raise SimError(f"the worker exited with code {code}")


def _build_and_post(
    client: ServiceClient,
    out_dir: Path,
    noise_profile: str,
    object_name: str | None = None,
    robot: RobotDescription | None = None,
) -> tuple[int, list[Path]]:
    """Build a library object's model by demonstration (the robot's own sensors, in the world
    its trials run in; default robot: the torso), post it, and save its aspect images when
    out_dir is given."""
    from planner.noise_profile import PROFILES
    from planner.objects import load_object
    from sim_worker.sim.robot import world_for
    from sim_worker.sim.robot_body import TORSO
    from sim_worker.sim.scene import Scene
    from sim_worker.trial.demonstration import (
        build_demonstration,
        post_demonstration,
        save_aspect_images,
    )

    profile = PROFILES[noise_profile]
    obj = None if object_name is None else load_object(object_name)
    robot = TORSO if robot is None else robot
    with Scene(world=world_for(profile), object_spec=obj, robot=robot) as scene:
        demo = build_demonstration(scene, profile=profile)
    images = list(save_aspect_images(demo, out_dir / "aspects")) if object_name is None else []
    return post_demonstration(client, demo, description="built by atg-worker demo"), images


def _queue_manipulations(
    client: ServiceClient, model_id: int, servo_mode: ServoMode, noise_profile: str
) -> list[int]:
    """One trial per structure under the demo's kinematic noise."""
    trial_ids = []
    for structure in DEMO_STRUCTURES:
        trial = client.create_trial(
            TrialIn(
                model_id=model_id,
                start="tool-in-view",
                goal="pregrasp",
                structure=structure,
                servo_mode=servo_mode,
                noise=Noise.model_validate(
                    {
                        "profile": noise_profile,
                        "slide_offsets_m": DEMO_NOISE_M,
                        "object_offset_m": [0.0, 0.0],
                    }
                ),
                seed=7,
            )
        )
        trial_ids.append(trial.id)
    noise_text = ", ".join(
        f"{k} {v[0] * 100:+.1f},{v[1] * 100:+.1f} cm" for k, v in DEMO_NOISE_M.items()
    )
    print(f"\nqueued trials {trial_ids} with kinematic noise {noise_text}")
    print(f"noise profile: {noise_profile} ({_profile_text(noise_profile)})")
    print("worker: atg-worker run (a separate process with its own MuJoCo renderer)")
    return trial_ids


def _print_reduction(finals: dict[str, float | None]) -> None:
    closed = finals.get(Structure.FUNNEL_SLIDE_FUNNEL)
    opened = finals.get(Structure.SLIDE_SLIDE)
    if closed is not None and opened:
        paper_opened = PAPER_TABLE1_CM[Structure.SLIDE_SLIDE]["complete"]
        paper_closed = PAPER_TABLE1_CM[Structure.FUNNEL_SLIDE_FUNNEL]["complete"]
        print(
            f"\nfunnels cut the final X-Y error from {opened:.2f} cm (slide-slide) to "
            f"{closed:.2f} cm (slide-funnel-slide-funnel): {100 * (1 - closed / opened):.0f}% "
            f"less (the paper: {paper_opened:.2f} -> {paper_closed:.2f} cm, "
            f"{PAPER_REDUCTION_PCT:.1f}%)"
        )


def run_demo(
    out_dir: Path,
    servo_mode: ServoMode,
    port: int | None,
    noise_profile: str = TOOLS_PROFILE,
    robot: RobotDescription | None = None,
) -> int:
    started = time.monotonic()
    with LocalStack(out_dir, port, stop_timeout_s=10.0) as stack:
        client = stack.start_service(retry_s=10.0)
        url = stack.url
        print(f"service: {url} on SQLite {stack.db_path} (log: {stack.log_path})")
        print("demonstration: parked -> hand beside the screwdriver -> pregrasp ...")
        model_id, pictures = _build_and_post(client, out_dir, noise_profile, robot=robot)
        model = client.get_model(model_id)
        print(
            f"model {model_id} '{model.name}': {len(model.aspects)} aspects "
            f"({', '.join(a.name for a in model.aspects)}), {len(model.edges)} slides; "
            f"aspect images: {out_dir / 'aspects'}/"
        )
        for structure in DEMO_STRUCTURES:
            _print_plan("plan", client.plan(model_id, "pregrasp", structure, start="tool-in-view"))
        trial_ids = _queue_manipulations(client, model_id, servo_mode, noise_profile)
        identify_id = queue_identify_demo(
            client, model_id, out_dir, noise_profile, servo_mode, robot
        )
        grasp_id = queue_fetch_demo(client, out_dir)
        # One worker process for every trial: each start costs about 2 s of imports.
        _run_worker(stack, out_dir, len(trial_ids) + 2)
        finals: dict[str, float | None] = {}
        videos: list[Path | None] = []
        for trial_id in trial_ids:
            trial = client.get_trial(trial_id)
            _print_trial(trial)
            finals[trial.structure] = trial.result.final_error_xy_cm if trial.result else None
            pictures += _save_images(client, trial, out_dir)
            videos.append(_save_video(client, trial, out_dir))
        _print_reduction(finals)
        identify = client.get_trial(identify_id)
        print()
        _print_identify(identify)
        videos.append(_save_video(client, identify, out_dir))
        grasp = client.get_trial(grasp_id)
        print_fetch_demo(grasp)
        videos.append(_save_video(client, grasp, out_dir))
        print(f"\npictures: {out_dir}/ ({len(pictures)} PNG: aspects, servo match pairs)")
        for video in (v for v in videos if v is not None):
            print(f"head-camera video: {video}")
        print(f"docs page (while the service runs): {url}/docs")
        print(f"browser view (while the service runs): {url}/ui/models/{model_id}")
        print(
            "to browse this run again: atg-service serve --database-url "
            f"sqlite:///{stack.db_path.resolve()}  then open "
            f"http://127.0.0.1:8000/ui/models/{model_id} (or /docs)"
        )
        print(f"demo finished in {time.monotonic() - started:.0f} s")
        return 0


#: The identify-then-manipulate part: a look-alike of the screwdriver on the stand, the
#: screwdriver, the look-alike and a distinct driver as candidates.
IDENTIFY_SCENE_OBJECT = "awl"
IDENTIFY_OTHERS = ("awl", "hex-driver")
IDENTIFY_MAX_ACTIONS = 6


def queue_identify_demo(
    client: ServiceClient,
    screwdriver_id: int,
    out_dir: Path,
    noise_profile: str,
    servo_mode: ServoMode,
    robot: RobotDescription | None = None,
) -> int:
    """Build the other candidates and queue one identify-then-manipulate trial with the
    look-alike on the stand; returns its id."""
    ids = [screwdriver_id]
    for name in IDENTIFY_OTHERS:
        ids.append(_build_and_post(client, out_dir, noise_profile, name, robot)[0])
    names = ", ".join(
        f"{n} (model {i})" for n, i in zip(("screwdriver", *IDENTIFY_OTHERS), ids, strict=True)
    )
    print(f"\nidentify-then-manipulate: candidates {names}; on the stand: {IDENTIFY_SCENE_OBJECT}")
    trial = client.create_trial(
        TrialIn(
            kind=TrialKind.IDENTIFY_THEN_MANIPULATE,
            models=ids,
            scene_object=IDENTIFY_SCENE_OBJECT,
            max_actions=IDENTIFY_MAX_ACTIONS,
            start="tool-in-view",
            goal="pregrasp",
            structure=Structure.FUNNEL_SLIDE_FUNNEL,
            servo_mode=servo_mode,
            noise=Noise.model_validate({"profile": noise_profile}),
            seed=7,
        )
    )
    return trial.id


def _print_identify(trial: TrialOut) -> None:
    result = trial.result
    found = result.identification if result else None
    history = trial.belief_history or []
    first = next((s for s in history if s.get("kind") == "update"), None)
    print(f"trial {trial.id}: {trial.status}, manipulation {result.outcome if result else '-'}")
    if first is not None:
        print(f"  first observation: model entropy {first['model_entropy_bits']:.3f} bits")
    for i, a in enumerate(found.actions if found else [], start=1):
        print(
            f"  {i}. {a.action:<12} model entropy {a.model_entropy_bits:.3f} bits "
            f"(decision {a.decision_ms:.1f} ms)"
        )
    if found:
        verdict = "right" if found.correct else "WRONG"
        print(
            f"  identified: {found.identified_object} (model "
            f"{found.identified_model_id}), true object {found.true_object}: "
            f"{verdict}; stopped by {found.stop_reason}"
        )
    final = result.final_error_xy_cm if result else None
    if final is not None:
        print(f"  final hand X-Y error vs the identified model's pregrasp: {final:.2f} cm")
    _print_ending(trial)


def _profile_text(name: str) -> str:
    if name == ProfileName.IDEAL:
        return "the world without sensor or robot error"
    return (
        "contacts, an arm under gravity, depth and RGB noise, camera pose, encoder and tool "
        "placement errors drawn per trial"
    )


def _demo(args: argparse.Namespace) -> int:
    # Checked before the service starts: a bad or unsupported robot costs nothing.
    robot = scene_robot(args.robot)
    return run_demo(
        Path(args.out), ServoMode(args.servo_mode), args.port, args.noise_profile, robot
    )


def add_demo(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="the main job: service, demonstration, certified plan, trials in simulation",
        description=__doc__,
    )
    p.add_argument("--out", default="atg-output/demo", help="output directory")
    add_servo_mode_flag(p)
    add_noise_profile_flag(p)
    add_robot_flag(p, what="of the demonstrations (the worker's trials run the torso)")
    p.add_argument("--port", type=int, default=None, help="service port (default: a free one)")
    p.set_defaults(command=_demo)
