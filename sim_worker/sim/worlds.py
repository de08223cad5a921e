"""The scene's worlds: one MJCF, simulated two ways (the closed set of their names, defined once).

IDEAL: no geom collides, the tool is fixed to its stand, the arm is gravity-compensated.
CONTACT: the arm, the tool, the stand and the table collide, the tool is a free body, and the
arm holds itself against gravity with finite gains and torque limits (contact_world.py).
"""

from __future__ import annotations

from enum import StrEnum

from sim_worker.errors import UnknownChoice


class World(StrEnum):
    """Which world a Scene simulates; a member is its string and compares equal to it."""

    IDEAL = "ideal"
    CONTACT = "contact"

    def __repr__(self) -> str:
        # Error messages quote values with !r: 'contact', as when the worlds were plain strings.
        return repr(self.value)


WORLDS: tuple[World, ...] = tuple(World)


def check_world(world: str) -> World:
    """`world` as a World, or UnknownChoice naming `world` and the known worlds."""
    if world not in WORLDS:
        raise UnknownChoice("world", world, WORLDS)
    return World(world)
