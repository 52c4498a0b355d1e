"""Turning raw perception into semantic-annotation geometry (pure functions, used by the control loop)."""
from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import LineString, MultiLineString

#: consecutive scan points farther apart than this (m) belong to different surfaces
CLUSTER_GAP = 0.25
#: polylines are simplified with this tolerance (m) before they become an SA geometry
SIMPLIFY_TOLERANCE = 0.02


def scan_surfaces(points: np.ndarray, gap: float = CLUSTER_GAP,
                  tolerance: float = SIMPLIFY_TOLERANCE) -> MultiLineString | None:
    """The surfaces a laser saw, from its hit points in beam order ((n, 2), map frame, m).

    Consecutive points closer than ``gap`` are joined into one polyline (a face of an object); a lone
    point becomes a 1 mm segment so that it keeps a place in the geometry. The polylines are simplified
    (``tolerance``), which keeps a buffered no-enter area (SB13) smooth and small: a straight face of
    a hundred points becomes a few vertices. Returns None for no points.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    if len(pts) == 0:
        return None
    jumps = np.flatnonzero(np.hypot(*np.diff(pts, axis=0).T) > gap) + 1
    lines = []
    for chunk in np.split(pts, jumps):
        if len(chunk) == 1:
            chunk = np.vstack([chunk, chunk + 1e-3])
        lines.append(LineString(chunk))
    geom = MultiLineString(lines)
    simplified = shapely.simplify(geom, tolerance, preserve_topology=False)
    if isinstance(simplified, LineString) and not simplified.is_empty:  # one surface: keep the Multi type
        simplified = MultiLineString([simplified])
    return simplified if isinstance(simplified, MultiLineString) and not simplified.is_empty else geom
