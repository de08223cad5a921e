"""Submitting the paper's section-5 experiments to the service and waiting for them.

The bodies are `POST /experiments`'s (docs/contract.md); the service expands each into its
trials, and workers run them. `params.max_iterations` is the funnel iteration cap of every trial
of the experiment; `params.noise_profile` the noise profile every trial runs under (the service
puts `{"profile": <it>}` into each trial's noise).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

from pydantic import BaseModel, ValidationError

from planner import ServoMode, paper
from planner.contract.experiments import (
    ConvergenceParams,
    ExperimentIn,
    ExperimentOut,
    IdentificationParams,
    RoaParams,
)
from planner.contract.trials import IDENTIFY_KINDS
from planner.enums import ExperimentKind, ExperimentStatus, Policy, RoaNoise
from planner.noise_profile import PROFILES, TOOLS_PROFILE
from sim_worker.errors import InvalidArgument
from sim_worker.experiments.naming import experiment_profile, roa_params
from sim_worker.remote.client import ServiceClient

#: The funnel aspects whose regions of attraction the paper measured.
ROA_ASPECTS = tuple(paper.PAPER_ROA_RADIUS_M)
#: A funnel-slide-funnel trial from the aspect's predecessor, the offset on the slide into it.
POST_SLIDE = RoaNoise.POST_SLIDE
#: Every region-of-attraction noise kind: the paper's two, and post-slide starts.
ROA_NOISE_KINDS: tuple[RoaNoise, ...] = tuple(RoaNoise)
#: The CLIs' default: the uncertain world (the API's default is "ideal").
DEFAULT_NOISE_PROFILE = TOOLS_PROFILE
NOISE_PROFILES: tuple[str, ...] = tuple(PROFILES)
POLL_S = 2.0
JsonDict = dict[str, Any]


def parse_profiles(text: str, flag: str = "--profiles") -> list[str]:
    """'ideal,realistic' -> ['ideal', 'realistic'] (order kept, duplicates dropped)."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise InvalidArgument(flag, text, "a comma-separated list of " + ", ".join(NOISE_PROFILES))
    for name in names:
        if name not in PROFILES:
            raise InvalidArgument(
                flag, name, "a comma-separated list of " + ", ".join(NOISE_PROFILES)
            )
    return list(dict.fromkeys(names))


def _checked(model: type[BaseModel], **fields: Any) -> BaseModel:
    """`model(**fields)`, or InvalidArgument naming the first bad field (before any request)."""
    try:
        return model(**fields)
    except ValidationError as exc:
        first = exc.errors()[0]
        loc = ".".join(str(p) for p in first.get("loc", ()))
        raise InvalidArgument(
            loc or model.__name__, first.get("input"), str(first["msg"])
        ) from None


def _body(kind: ExperimentKind, params: BaseModel, **fields: Any) -> ExperimentIn:
    """The POST /experiments body: only the params given are sent (the service fills in its
    defaults, as it always has)."""
    sent = params.model_dump(mode="json", exclude_unset=True)
    body = _checked(ExperimentIn, kind=kind, params=sent, **fields)
    assert isinstance(body, ExperimentIn)
    return body


def body_json(body: ExperimentIn) -> JsonDict:
    """What is posted: the fields that were set."""
    return body.model_dump(mode="json", exclude_unset=True)


def create(client: ServiceClient, body: ExperimentIn) -> ExperimentOut:
    """POST /experiments: the created experiment, parsed."""
    return ExperimentOut.model_validate(client.create_experiment(body_json(body)))


def roa_body(
    model_id: int,
    aspect: str,
    noise: str,
    grid_size: int,
    max_iterations: int,
    half_range_m: float | None = None,
    seed: int = 0,
    servo_mode: ServoMode = ServoMode.PROBE_GN,
    noise_profile: str = DEFAULT_NOISE_PROFILE,
) -> ExperimentIn:
    """The POST /experiments body of one region-of-attraction grid (half_range_m None: the
    service's default for the aspect)."""
    half = {} if half_range_m is None else {"half_range_m": half_range_m}
    params = _checked(
        RoaParams,
        aspect=aspect,
        noise=noise,
        grid_size=grid_size,
        max_iterations=max_iterations,
        noise_profile=noise_profile,
        **half,
    )
    return _body(ExperimentKind.ROA, params, model_id=model_id, seed=seed, servo_mode=servo_mode)


def convergence_body(
    model_id: int,
    max_iterations: int,
    seed: int = 0,
    servo_mode: ServoMode = ServoMode.PROBE_GN,
    noise_profile: str = DEFAULT_NOISE_PROFILE,
) -> ExperimentIn:
    """The POST /experiments body of the 72-case convergence test (both structures)."""
    params = _checked(ConvergenceParams, max_iterations=max_iterations, noise_profile=noise_profile)
    return _body(
        ExperimentKind.CONVERGENCE, params, model_id=model_id, seed=seed, servo_mode=servo_mode
    )


#: The identification experiment's action choosers (the service's next-action policies).
POLICIES: tuple[str, ...] = tuple(Policy)
IDENTIFY_TRIAL_KINDS: tuple[str, ...] = IDENTIFY_KINDS


def identification_body(
    models: Sequence[int] | None = None,
    scene_objects: Sequence[str] | None = None,
    seeds_per_object: int = 5,
    policies: Sequence[str] = POLICIES,
    noise_profile: str = DEFAULT_NOISE_PROFILE,
    max_actions: int = 20,
    stop_entropy_bits: float = 0.2,
    horizon: int = 2,
    trial_kind: str = "identify",
    seed: int = 0,
    servo_mode: ServoMode = ServoMode.PROBE_GN,
) -> ExperimentIn:
    """The POST /experiments body of an identification experiment (models None: every posted
    library object's newest model; scene_objects None: the candidates' objects)."""
    chosen: JsonDict = {}
    if models is not None:
        chosen["models"] = list(models)
    if scene_objects is not None:
        chosen["scene_objects"] = list(scene_objects)
    params = _checked(
        IdentificationParams,
        seeds_per_object=seeds_per_object,
        policies=list(policies),
        noise_profile=noise_profile,
        max_actions=max_actions,
        stop_entropy_bits=stop_entropy_bits,
        horizon=horizon,
        trial_kind=trial_kind,
        **chosen,
    )
    return _body(ExperimentKind.IDENTIFICATION, params, seed=seed, servo_mode=servo_mode)


def parse_names(text: str, flag: str, choices: Sequence[str]) -> list[str]:
    """'a,b' -> ['a', 'b'], each one of `choices` (order kept, duplicates dropped)."""
    names = list(dict.fromkeys(n.strip() for n in text.split(",") if n.strip()))
    expected = "a comma-separated list of " + ", ".join(choices)
    if not names:
        raise InvalidArgument(flag, text, expected)
    for name in names:
        if name not in choices:
            raise InvalidArgument(flag, name, expected)
    return names


def parse_ids(text: str, flag: str) -> list[int]:
    """'3,4,5' -> [3, 4, 5]: model ids."""
    try:
        ids = [int(n) for n in text.split(",") if n.strip()]
    except ValueError:
        ids = []
    if not ids or any(i < 1 for i in ids):
        raise InvalidArgument(flag, text, "a comma-separated list of model ids (>= 1)")
    return ids


def experiment_bodies(
    model_id: int,
    mode: ServoMode,
    grid_size: int,
    roa_max_iterations: int,
    convergence_max_iterations: int,
    roa: bool,
    seed: int = 0,
    half_ranges_m: Mapping[str, float] | None = None,
    noise_kinds: Sequence[str] = ROA_NOISE_KINDS,
    noise_profile: str = DEFAULT_NOISE_PROFILE,
    grid_sizes: Mapping[str, int] | None = None,
) -> list[ExperimentIn]:
    """Every roa grid (both aspects, the noise kinds) and the convergence test, for one mode and
    one noise profile. half_ranges_m: grid half-range per "aspect/noise" or per aspect (else the
    service's default); grid_sizes: cells per side per noise kind (else grid_size)."""
    halves = half_ranges_m or {}
    sizes = grid_sizes or {}
    bodies: list[ExperimentIn] = []
    if roa:
        for aspect in ROA_ASPECTS:
            for noise in noise_kinds:
                half = halves.get(f"{aspect}/{noise}")
                half = half if half is not None else halves.get(aspect)
                size = sizes.get(noise, grid_size)
                bodies.append(
                    roa_body(
                        model_id,
                        aspect,
                        noise,
                        size,
                        roa_max_iterations,
                        half,
                        seed,
                        mode,
                        noise_profile,
                    )
                )
    bodies.append(convergence_body(model_id, convergence_max_iterations, seed, mode, noise_profile))
    return bodies


#: Claim order of the region-of-attraction grids: relative first, then post-slide (whose
#: accurate radius is the one written back), then object.
_NOISE_PRIORITY: dict[str, int] = {RoaNoise.RELATIVE: 1, RoaNoise.POST_SLIDE: 2, RoaNoise.OBJECT: 3}


def claim_priority(body: ExperimentIn) -> int:
    """Sort key: workers claim the oldest trial first, so submit the convergence tests, then the
    relative-noise grids, then the post-slide grids, then the object-noise grids."""
    if body.kind != ExperimentKind.ROA:
        return 0 if body.kind == ExperimentKind.CONVERGENCE else len(_NOISE_PRIORITY) + 1
    return _NOISE_PRIORITY[RoaParams.model_validate(body.params).noise]


def submit_phases(
    bodies: Sequence[ExperimentIn],
) -> tuple[list[ExperimentIn], list[ExperimentIn]]:
    """(first, then): the convergence tests of every servo mode but paper wait for the grids,
    so that their funnels' certificates are the radii the grids wrote back. Paper mode's test
    goes first: its grids run with the J_v it learned online there."""
    waits = [
        b
        for b in bodies
        if b.kind == ExperimentKind.CONVERGENCE and b.servo_mode != ServoMode.PAPER
    ]
    if not any(b.kind == ExperimentKind.ROA for b in bodies):
        return list(bodies), []
    return [b for b in bodies if b not in waits], waits


def progress_line(experiments: Sequence[ExperimentOut]) -> str:
    parts = []
    for e in experiments:
        p = e.progress
        label = str(e.kind) if e.kind != ExperimentKind.ROA else f"roa {roa_params(e).aspect}"
        label += f" {experiment_profile(e)}"
        dead = f", {p.dead} dead" if p.dead else ""
        parts.append(f"#{e.id} {label} {p.finished}/{p.total}{dead}")
    return " | ".join(parts)


def wait_for(
    client: ServiceClient, ids: Sequence[int], poll_s: float = POLL_S, show: bool = True
) -> list[ExperimentOut]:
    """Poll until every experiment is done; a progress bar (tqdm) over all their cases."""
    from tqdm import tqdm

    def get(i: int) -> ExperimentOut:
        return ExperimentOut.model_validate(client.get_experiment(i))

    experiments = [get(i) for i in ids]
    total = sum(e.progress.total for e in experiments)
    with tqdm(total=total, unit="case", disable=not show, dynamic_ncols=True) as bar:
        while True:
            finished = sum(e.progress.finished for e in experiments)
            bar.set_postfix_str(progress_line(experiments)[-120:], refresh=False)
            bar.update(finished - bar.n)
            if all(e.status == ExperimentStatus.DONE for e in experiments):
                return experiments
            time.sleep(poll_s)
            experiments = [
                get(e.id) if e.status != ExperimentStatus.DONE else e for e in experiments
            ]
