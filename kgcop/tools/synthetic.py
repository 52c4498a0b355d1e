"""Synthetic warehouse-like semantic maps for benchmarks and scaling tests.

A warehouse is a grid of *bays* (10 m x 5 m, metres, map frame). Each bay holds one aisle lane (2.5 m
wide, driving direction alternating per row), two rack strips (``kg:Wall``), one pillar (``kg:Pillar``)
intruding 0.35 m into the lane, every 5th bay a goal (``kg:Goal``, 1.5 m long, across the lane's width, so
that a robot driving down the lane stops in it) and every 10th bay a functional area
(``kg:FunctionalArea``, a packing table) overlapping the lane's edge. Four outer walls
enclose the grid. :func:`make_warehouse` returns it as a GeoJSON FeatureCollection (the format of
``kgcop/data/maps/*.geojson``); :data:`WAREHOUSE_BEHAVIORS_TTL` holds SBs in the style of Table 1 whose
work grows with the map (no-enter on every wall and pillar, avoid areas around every pillar in a lane, ...)
plus three continuous SBs on humans and laser points.
"""
from __future__ import annotations

import math
import random
from typing import Any

__all__ = ["BAY_LENGTH", "BAY_WIDTH", "WAREHOUSE_BEHAVIORS_TTL", "first_goal_and_start", "make_warehouse"]

#: bay size along x and y (m)
BAY_LENGTH = 10.0
BAY_WIDTH = 5.0


def _rect(x0: float, y0: float, x1: float, y1: float) -> dict[str, Any]:
    def r(v: float) -> float:
        return round(v, 4)

    return {"type": "Polygon",
            "coordinates": [[[r(x0), r(y0)], [r(x1), r(y0)], [r(x1), r(y1)], [r(x0), r(y1)], [r(x0), r(y0)]]]}


def _feature(fid: str, sa_type: str, geometry: dict[str, Any], **props: Any) -> dict[str, Any]:
    return {"type": "Feature", "properties": {"id": fid, "SA_type": sa_type, **props}, "geometry": geometry}


def make_warehouse(n_static_sas: int, seed: int = 0) -> dict[str, Any]:
    """A GeoJSON FeatureCollection with about ``n_static_sas`` (exactly that many, for n >= 8) static SAs.

    Deterministic for a given ``seed`` (which jitters rack lengths and pillar positions). Bays are added
    row by row until the count is reached; the last bay may be incomplete. Every goal lies inside its
    lane; lanes are 2.5 m wide.
    """
    if n_static_sas < 8:
        raise ValueError("a warehouse needs at least 8 static SAs (4 outer walls and one bay)")
    rng = random.Random(seed)
    budget = n_static_sas - 4
    per_bay = 4.3  # lane, 2 racks, pillar, + 0.2 goal + 0.1 functional area on average
    n_bays = max(1, math.ceil(budget / per_bay))
    cols = max(1, round(math.sqrt(n_bays * BAY_WIDTH / BAY_LENGTH)))
    features: list[dict[str, Any]] = []
    k = 0
    while len(features) < budget:
        row, col = divmod(k, cols)
        x0, y0 = col * BAY_LENGTH, row * BAY_WIDTH
        tag = f"{row}_{col}"
        direction = [1, 0] if row % 2 == 0 else [-1, 0]
        lane_y0, lane_y1 = y0 + 1.25, y0 + 3.75
        jitter = rng.uniform(0.0, 0.4)
        items = [_feature(f"L_{tag}", "Lane", _rect(x0, lane_y0, x0 + BAY_LENGTH, lane_y1), direction=direction)]
        if k % 5 == 0:
            items.append(_feature(f"G_{tag}", "Goal", _rect(x0 + 3.5, lane_y0, x0 + 5.0, lane_y1)))
        items += [
            _feature(f"R_{tag}_s", "Wall", _rect(x0 + 0.5 + jitter, y0 + 0.1, x0 + 9.5 - jitter, y0 + 0.9)),
            _feature(f"R_{tag}_n", "Wall", _rect(x0 + 0.5 + jitter, y0 + 4.1, x0 + 9.5 - jitter, y0 + 4.9)),
        ]
        px = x0 + rng.uniform(1.0, 8.4)
        items.append(_feature(f"P_{tag}", "Pillar", _rect(px, lane_y0 - 0.25, px + 0.6, lane_y0 + 0.35)))
        if k % 10 == 3:
            items.append(_feature(f"FA_{tag}", "FunctionalArea",
                                  _rect(x0 + 6.0, lane_y1 - 0.3, x0 + 8.0, lane_y1 + 0.3), label="packing table"))
        features.extend(items[: budget - len(features)])
        k += 1
    rows = (k - 1) // cols + 1
    w, h = cols * BAY_LENGTH, rows * BAY_WIDTH
    outer = [
        _feature("W_south", "Wall", _rect(-0.2, -0.2, w + 0.2, 0.0)),
        _feature("W_north", "Wall", _rect(-0.2, h, w + 0.2, h + 0.2)),
        _feature("W_west", "Wall", _rect(-0.2, 0.0, 0.0, h)),
        _feature("W_east", "Wall", _rect(w, 0.0, w + 0.2, h)),
    ]
    return {"type": "FeatureCollection", "name": f"warehouse_{n_static_sas}_{seed}", "features": outer + features}


def first_goal_and_start(warehouse: dict[str, Any]) -> tuple[str, tuple[float, float, float]]:
    """The first goal of a warehouse and a robot start pose (x, y, theta) in the same lane, facing the goal.

    The goal sits in the west half of its lane, so the lane's ``toward_destination`` direction (from the
    lane's centre toward the goal, see :class:`kgcop.runtime.behavior_map.BehaviorMap`) points west (-x): the robot
    starts on the lane's centre line 3 m east of the goal (1 m short of the bay's east end) heading west
    (theta = pi), so that a closed-loop run drives about 3.5 m to it.
    """
    for f in warehouse["features"]:
        if f["properties"]["SA_type"] == "Goal":
            (_, y0), (x1, _), (_, y1) = f["geometry"]["coordinates"][0][:3]
            return f["properties"]["id"], (x1 + 3.0, (y0 + y1) / 2, math.pi)
    raise ValueError("the warehouse has no goal")


#: Semantic behaviors in the style of Table 1 for warehouse maps (Turtle, app namespace).
WAREHOUSE_BEHAVIORS_TTL = """
@prefix kg: <https://w3id.org/kgcop#> .
@prefix :   <https://w3id.org/kgcop/app/> .

:SA_wall a kg:SemanticAnnotation ; kg:SA_type kg:Wall ; kg:displaceable false .
:SA_pillar a kg:SemanticAnnotation ; kg:SA_type kg:Pillar ; kg:displaceable false .
:SA_lane a kg:SemanticAnnotation ; kg:SA_type kg:Lane ; kg:displaceable false .
:SA_fa a kg:SemanticAnnotation ; kg:SA_type kg:FunctionalArea ; kg:displaceable false .
:SA_destination a kg:SemanticAnnotation ; kg:SA_type kg:Destination ; kg:displaceable false .
:SA_robot a kg:SemanticAnnotation ; kg:SA_type kg:Robot ; kg:displaceable true .
:SA_human a kg:SemanticAnnotation ; kg:SA_type kg:Human ; kg:displaceable true .
:SA_laser a kg:SemanticAnnotation ; kg:SA_type kg:UnclassifiedLaserpoint ; kg:displaceable true .

:own_lane kg:filter_SQ kg:Contains ; kg:first_argument :lane_to_goal ; kg:second_argument :SA_robot .
:lane_to_goal kg:filter_SQ kg:Contains ; kg:first_argument :SA_lane ; kg:second_argument :SA_destination .
:pillars_in_lanes kg:filter_SQ kg:Intersects ; kg:first_argument :SA_pillar ; kg:second_argument :SA_lane .
:fas_in_lanes kg:filter_SQ kg:Intersects ; kg:first_argument :SA_fa ; kg:second_argument :SA_lane .
:humans_in_lanes kg:filter_SQ kg:Intersects ; kg:first_argument :SA_human ; kg:second_argument :SA_lane .

:WB01 kg:execute_EB kg:EB_stop ; kg:intention_type kg:CompleteTask ; kg:EB_parameter_value () ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :SA_destination ; kg:transformation_parameter_value () ] .
:WB02 kg:execute_EB kg:EB_drive ; kg:intention_type kg:Progress ;
    kg:EB_parameter_value ( "1.0 m/s" "40 deg/s" "toward_destination" ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :own_lane ; kg:transformation_parameter_value () ] .
:WB03 kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Safety ; kg:EB_parameter_value ( 0.3 0.5 ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_BufferArea ;
        kg:execute_transformation_on :pillars_in_lanes ; kg:transformation_parameter_value ( 0.3 ) ] .
:WB04 kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Safety ; kg:EB_parameter_value ( 0.3 0.5 ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_AreaInDirection ;
        kg:execute_transformation_on :pillars_in_lanes ; kg:transformation_parameter_value ( "against_lane_direction" 1.0 0.6 ) ] .
:WB05 kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Safety ; kg:EB_parameter_value ( 0.3 0.5 ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :fas_in_lanes ; kg:transformation_parameter_value () ] .
:WB06 kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Progress ; kg:EB_parameter_value ( 0.5 0.5 ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_AroundArea ;
        kg:execute_transformation_on :own_lane ; kg:transformation_parameter_value ( 0.5 ) ] .
:WB07 kg:execute_EB kg:EB_no_enter ; kg:intention_type kg:NoDamage ; kg:EB_parameter_value () ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :SA_wall ; kg:transformation_parameter_value () ] .
:WB08 kg:execute_EB kg:EB_no_enter ; kg:intention_type kg:NoDamage ; kg:EB_parameter_value () ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_EqualArea ;
        kg:execute_transformation_on :SA_pillar ; kg:transformation_parameter_value () ] .
:WB11 kg:execute_EB kg:EB_avoid ; kg:intention_type kg:Safety ; kg:EB_parameter_value ( 0.3 0.5 ) ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_HumanInDirection ;
        kg:execute_transformation_on :SA_human ; kg:transformation_parameter_value ( 1.0 1.5 ) ] .
:WB12 kg:execute_EB kg:EB_no_enter ; kg:intention_type kg:NoDamage ; kg:EB_parameter_value () ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_HumanInDirection ;
        kg:execute_transformation_on :humans_in_lanes ; kg:transformation_parameter_value ( 0.4 0.4 ) ] .
:WB13 kg:execute_EB kg:EB_no_enter ; kg:intention_type kg:NoDamage ; kg:EB_parameter_value () ;
    kg:description_geometry_BA [ kg:transformation_query kg:SQ_BufferArea ;
        kg:execute_transformation_on :SA_laser ; kg:transformation_parameter_value ( 0.1 ) ] .
"""
