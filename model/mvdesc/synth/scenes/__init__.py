"""Procedurally generated indoor scenes at real scale, as Open3D triangle meshes.

World frame: metres, z up, the floor at z = 0, the room's inside is the box
``[0, width] x [0, depth] x [0, height]``. A scene is a room shell (floor, ceiling, four walls
with doors, windows and alcoves cut out of them, skirting boards), furniture assembled from
parts (tables with chairs, desks, chairs, shelves, cabinets, sofas, beds, counters, lamps,
plants), wall items (pictures, a TV, wall shelves, clocks) and clutter of many shapes (boxes,
cylinders, spheres, cones, tori, polyhedra, bottles, mugs, book stacks) standing on the
furniture's surfaces and on the floor.

Every furniture item has a floor footprint (an oriented rectangle) kept inside the room and
clear of the other footprints, of the door swing areas and of the alcoves; the footprints also
tell the trajectory generator where a person can walk (``Room.is_free``).

Modules, by what they build: :mod:`.mesh` (the triangle-mesh builder and its primitives),
:mod:`.geometry` (footprints, support surfaces), :mod:`.shell` (walls, openings, floor and
ceiling), :mod:`.furniture_home` and :mod:`.furniture_fixtures` (the furniture builders),
:mod:`.furniture` (their registry and placement), :mod:`.clutter` (small objects and wall
items), :mod:`.kinds` (the room kinds) and :mod:`.rooms` (:class:`Room`, :func:`generate_room`).
"""

from __future__ import annotations

from .clutter import CLUTTER
from .furniture import FURNITURE
from .geometry import Footprint, Surface
from .kinds import ROOM_KINDS, RoomKind
from .mesh import MeshBuilder
from .rooms import Room, generate_room
from .shell import WALL_THICKNESS, Opening, _openings  # noqa: F401 - _openings: the tests draw openings alone

__all__ = ["CLUTTER", "FURNITURE", "ROOM_KINDS", "WALL_THICKNESS", "Footprint", "MeshBuilder", "Opening", "Room", "RoomKind",
           "Surface", "generate_room"]
