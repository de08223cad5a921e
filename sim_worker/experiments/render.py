"""The report's thin renderer: Jinja2 over sim_worker/experiments/templates, with the
formatting filters of sim_worker.experiments.formatting. Markdown, so nothing is escaped;
block tags take their whole line, so a template line is an output line."""

from __future__ import annotations

from functools import cache
from typing import Any

from jinja2 import Environment, PackageLoader, StrictUndefined

from sim_worker.experiments.formatting import FILTERS
from sim_worker.experiments.naming import experiment_profile


@cache
def environment() -> Environment:
    env = Environment(
        loader=PackageLoader("sim_worker.experiments", "templates"),
        autoescape=False,  # markdown, not HTML
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
        undefined=StrictUndefined,  # a misspelt name fails, never renders empty
        extensions=["jinja2.ext.do"],
    )
    env.filters.update(FILTERS)
    env.filters["profile"] = experiment_profile
    return env


def render(template: str, **context: Any) -> str:
    """The template `template` rendered over `context`."""
    return environment().get_template(template).render(**context)
