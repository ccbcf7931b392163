"""The room kinds: what a kitchen, an office, a bedroom, a bathroom, a corridor, a lab, a living
room and a store room hold (sizes, furniture and clutter weights, densities, openings)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RoomKind:
    """What a kind of room holds. Sizes (min, max) in metres; ``furniture``: kind -> (weight,
    most per room); ``items``: furniture count range before ``area_per_item`` adds one per so
    many square metres; ``clutter``: clutter kind -> weight; ``density``: clutter items per
    square metre of support surface; ``floor_items``: loose floor clutter count range."""

    width: tuple[float, float]
    depth: tuple[float, float]
    height: tuple[float, float]
    furniture: dict
    clutter: dict
    items: tuple[int, int] = (6, 12)
    area_per_item: float = 4.0
    density: tuple[float, float] = (15.0, 40.0)
    floor_items: tuple[int, int] = (4, 14)
    doors: tuple[int, int] = (1, 2)
    windows: tuple[int, int] = (0, 3)


_EVERYDAY = {"box": 3, "cylinder": 2, "sphere": 1, "cone": 1, "torus": 1, "bottle": 2, "mug": 2, "book_stack": 2,
             "polyhedron": 1, "book_row": 2, "capsule": 1, "blob": 2, "bowl": 2, "plate": 1, "cable": 1}
ROOM_KINDS: dict[str, RoomKind] = {
    "kitchen": RoomKind((3.0, 6.0), (2.6, 5.0), (2.4, 3.0),
                        {"counter": (4, 3), "cabinet": (2, 3), "fridge": (2, 1), "stove": (2, 1), "dining": (1, 1),
                         "table": (1, 1), "shelf": (1, 2), "stool": (2, 4), "plant": (0.5, 1)},
                        {**_EVERYDAY, "bottle": 4, "mug": 4, "bowl": 4, "plate": 4, "spray": 2, "book_stack": 0.5,
                         "book_row": 0.5}, density=(25.0, 50.0)),
    "office": RoomKind((3.0, 7.5), (3.0, 6.5), (2.5, 3.1),
                       {"desk": (5, 6), "shelf": (2, 3), "cabinet": (2, 3), "table": (1, 2), "rack": (1, 2),
                        "plant": (1, 3), "armchair": (0.5, 1), "lamp": (0.5, 1)},
                       {**_EVERYDAY, "book_row": 4, "book_stack": 4, "box": 4, "cable": 3, "mug": 3}),
    "bedroom": RoomKind((2.8, 5.5), (2.8, 5.0), (2.4, 2.9),
                        {"bed": (4, 2), "wardrobe": (3, 2), "cabinet": (2, 3), "desk": (1, 1), "shelf": (1, 2),
                         "lamp": (1, 2), "armchair": (1, 1), "plant": (0.5, 1)},
                        {**_EVERYDAY, "blob": 4, "book_stack": 3, "towel": 2}, items=(4, 9)),
    "bathroom": RoomKind((1.8, 3.2), (1.8, 3.2), (2.3, 2.7),
                         {"bathtub": (3, 1), "toilet": (3, 1), "washbasin": (3, 2), "cabinet": (1, 2), "shelf": (1, 1),
                          "rack": (0.5, 1), "plant": (0.3, 1)},
                         {"bottle": 4, "spray": 3, "towel": 4, "blob": 2, "cylinder": 2, "box": 1, "bowl": 1, "mug": 1},
                         items=(3, 6), area_per_item=3.0, density=(20.0, 45.0), floor_items=(0, 4), windows=(0, 1)),
    "corridor": RoomKind((1.4, 2.2), (4.0, 9.0), (2.4, 3.0),
                         {"bench": (3, 2), "coat_rack": (2, 2), "cabinet": (2, 2), "shelf": (1, 2), "plant": (2, 3),
                          "box_stack": (1, 2)},
                         {**_EVERYDAY, "blob": 3, "box": 3}, items=(2, 6), area_per_item=6.0, floor_items=(1, 6),
                         doors=(2, 4), windows=(0, 1)),
    "lab": RoomKind((3.5, 7.5), (3.0, 6.5), (2.6, 3.2),
                    {"lab_bench": (5, 5), "rack": (2, 3), "shelf": (1, 2), "cabinet": (2, 3), "stool": (2, 5),
                     "fridge": (0.5, 1), "desk": (0.5, 1)},
                    {"flask": 5, "tube_rack": 3, "bottle": 4, "box": 3, "cable": 2, "cylinder": 2, "spray": 1,
                     "polyhedron": 1, "capsule": 1, "bowl": 1}, density=(25.0, 55.0)),
    "living_room": RoomKind((3.5, 7.5), (3.5, 6.5), (2.4, 3.1),
                            {"sofa": (4, 2), "armchair": (3, 2), "coffee_table": (3, 2), "shelf": (2, 3),
                             "cabinet": (2, 2), "lamp": (2, 2), "plant": (2, 3), "table": (1, 1), "dining": (0.5, 1)},
                            {**_EVERYDAY, "blob": 3, "book_row": 3, "bowl": 2}),
    "store_room": RoomKind((2.2, 5.0), (2.2, 5.0), (2.3, 3.0),
                           {"rack": (5, 6), "box_stack": (4, 8), "shelf": (2, 3), "cabinet": (1, 2)},
                           {"box": 6, "blob": 3, "cylinder": 2, "bottle": 2, "capsule": 1, "polyhedron": 1, "cable": 1,
                            "spray": 1, "towel": 1},
                           items=(5, 10), area_per_item=2.0, density=(30.0, 60.0), floor_items=(4, 12), windows=(0, 1)),
}
