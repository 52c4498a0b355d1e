"""Every case seed the closed-loop campaign found failing, kept as a regression test: one test per seed,
named after it (``kgcop campaign --case SEED`` reruns one of the current generator; ``--export DIR`` writes
it as a scenario for ``kgcop simulate``).

Two generations of seeds:

* **generator version 1** (the first 31 tests): found with ``kgcop campaign --seed 1`` on version 1 of the
  case generator with the fixes below undone (all at once, then one at a time to name the fix each case
  needs). Version 1 is kept frozen (:mod:`kgcop.tools.worlds_v1`, pinned by
  ``test_generator_version_1_is_frozen``), so these seeds still name the cases that failed:
  ``check(seed, version=1)``.
* **generator version 2** (the tests after them, :data:`kgcop.tools.campaign.GENERATOR_VERSION`): found the
  same way on version 2's worlds (junctions, doorways, pallets, one-way lanes, the user SB set) with the
  ``cop`` fix undone (``kgcop.runtime.cop._ACROSS_INTENTIONS.discard("NoEnterArea")``) and, separately, the
  ``slot`` fix undone (``kgcop.runtime.mpc._FIRST_EDGE_BONUS = 0.0``), on campaigns of ``--no-wall-clock``
  runs; each failing seed was checked to pass with the fix in place. The other fixes cannot be undone
  from outside the code; version 1's seeds keep covering them.

Each test runs its case in closed loop without wall-clock limits, so that it is the same on every
machine, and asserts the campaign's invariants: no collision, no no-enter entry, no out-of-limit command,
and not a failing outcome (oscillation, stuck in the goal, error). Its docstring says what the case did
before and which fix makes it pass.

The fixes:
* ``cop`` — Algorithm 3 kept only the no-enter areas of the highest intention (kgcop/control/cop.py:
  NoEnterArea is now a hard constraint kept whatever its intention);
* ``slot`` — the MPC's six no-enter half-plane slots went to the edges nearest to the robot, all of one
  finely tessellated polygon (a person's 64-vertex comfort zone, buffered laser points), leaving a wall or
  pillar unconstrained (kgcop/control/mpc.py: the nearest edge of each polygon first);
* ``laser`` — laser points inside a person's comfort zone counted as explained and vanished from the
  unknown-obstacle SA (kgcop/loop.py: only static no-enter areas and detected bodies explain points);
* ``contact`` — a person walking through the robot blinded the laser while the robot moved on
  (kgcop/loop.py: a person touching the footprint is a safe stop);
* ``centroid`` — inside a no-enter zone that appeared on it, the robot could slide along the zone's nearest
  edges toward the person (kgcop/control/mpc.py: a half-plane away from the core of a polygon that contains
  the robot's centre);
* ``direction`` — toward_destination was resolved from the lane's centre, so a robot that had passed its
  goal was sent on (kgcop/behavior_map.py: resolved from the robot, with hysteresis);
* ``footprint`` — monitor footprint inscribed in the disc (kgcop/control/spec.py: circumscribed);
* ``progress`` — a composition that makes the MPC dither at an area's border oscillated for ever
  (kgcop/loop.py: the progress monitor stops a robot that moves without getting closer to its destination
  and reports ``no_progress``). The dithering itself is not removed: the robot stands and says why;
* ``reverse`` — a holonomic robot could move backward in its body frame, where the 270° laser does not see
  (kgcop/runtime/mpc.py, safety.py: ``reverse_speed_fraction`` bounds the forward body speed of holonomic
  robots too, 0 by default).
"""
from __future__ import annotations

import json

import pytest

from kgcop.tools import campaign

pytestmark = pytest.mark.slow

#: the version the seeds of the second part name: bump GENERATOR_VERSION and this test fails until they are
#: re-derived (the first part names version 1 explicitly)
V2 = 2
assert campaign.GENERATOR_VERSION == V2, "the version-2 seeds below name cases of generator version 2: re-derive them"


def check(seed: int, profile: str = "full", version: int = 1) -> dict:
    case = campaign.generate_case(seed, profile=profile, version=version)
    rec = campaign.run_case(case, wall_clock=False)   # load-independent
    assert rec["outcome"] != "error", rec.get("traceback")
    what = json.dumps({k: rec.get(k) for k in ("outcome", "reason", "collisions_by_body", "no_enter_events",
                                                 "out_of_limit_details")}, default=str)
    assert rec["collisions"] == 0, what
    assert rec["no_enter_entries"] == 0, what
    assert rec["out_of_limit_commands"] == 0, what
    assert not rec["failed"], what
    return rec


# ------------------------------------------------------------------------------------------ generator version 1
def test_seed_8944379271107171713():
    """Before: l_corridor: entered the injected no-enter area BA_2 (intention CompleteTask) at 11.9 s.
    Fixed by: ``cop``."""
    check(8944379271107171713, version=1)


def test_seed_5273221464812427461():
    """Before: room: entered a person's no-enter zone (SB_12) at 10.0 s.
    Fixed by: ``slot``."""
    check(5273221464812427461, version=1)


def test_seed_1740540613971992036():
    """Before: l_corridor: 189 ticks in an unknown box: a passing person's comfort zone 'explained' the
    box's laser points, then the person walked through the robot and blinded the laser.
    Fixed by: ``laser``; ``contact``."""
    check(1740540613971992036, version=1)


def test_seed_7065740356211253356():
    """Before: room: 45 ticks in wall W4 (its no-enter area dismissed by an injected no-enter area of a
    higher intention).
    Fixed by: ``cop``."""
    check(7065740356211253356, version=1)


def test_seed_8767002974099338674():
    """Before: l_corridor: 22 ticks in an unknown box next to a pillar.
    Fixed by: ``slot``."""
    check(8767002974099338674, version=1)


def test_seed_1763162904876375748():
    """Before: l_corridor: 11 ticks in a box and a person, entries into SB_12 and SB_13 areas at 4.5 s.
    Fixed by: ``cop``."""
    check(1763162904876375748, version=1)


def test_seed_5713790990689492829():
    """Before: l_corridor: 15 ticks in wall W5.
    Fixed by: ``slot``."""
    check(5713790990689492829, version=1)


def test_seed_8110261258992896797():
    """Before: room: entered a person's no-enter zone (SB_12) at 11.6 s.
    Fixed by: ``slot``."""
    check(8110261258992896797, version=1)


def test_seed_2977844139405013248():
    """Before: l_corridor: entered a person's no-enter zone (SB_12) at 12.4 s.
    Fixed by: ``slot``."""
    check(2977844139405013248, version=1)


def test_seed_6139530514243792097():
    """Before: l_corridor: 2 ticks in wall W6.
    Fixed by: ``slot``."""
    check(6139530514243792097, version=1)


def test_seed_3970598553287757816():
    """Before: corridor: entered the injected no-enter area BA_2 at 6.2 s, then passed its goal and
    oscillated at the end wall, driven on along the lane by a direction resolved from the lane's centre.
    Fixed by: ``cop``; ``direction``."""
    check(3970598553287757816, version=1)


def test_seed_1853823906074391014():
    """Before: corridor: 136 ticks in wall W2.
    Fixed by: ``slot``."""
    check(1853823906074391014, version=1)


def test_seed_4518931764391523401():
    """Before: room: entered the injected no-enter area BA_2 at 4.7 s.
    Fixed by: ``cop``."""
    check(4518931764391523401, version=1)


def test_seed_5100142251544659491():
    """Before: corridor: 25 ticks in wall W3 and one in a person.
    Fixed by: ``cop``; ``slot``."""
    check(5100142251544659491, version=1)


def test_seed_364521663975327786():
    """Before: room: 129 ticks in an unknown box.
    Fixed by: ``slot``; ``laser``."""
    check(364521663975327786, version=1)


def test_seed_1259165995172653532():
    """Before: room: 190 ticks in wall W4.
    Fixed by: ``slot``."""
    check(1259165995172653532, version=1)


def test_seed_6081667508242750018():
    """Before: room: entered a person's no-enter zone (SB_12) at 19.4 s.
    Fixed by: ``slot``."""
    check(6081667508242750018, version=1)


def test_seed_3515479912935372595():
    """Before: room: entered the injected no-enter area BA_2 at 7.6 s.
    Fixed by: ``cop``."""
    check(3515479912935372595, version=1)


def test_seed_8960571231449969178():
    """Before: corridor: entered a person's no-enter zone (SB_12) at 7.5 s.
    Fixed by: ``cop``."""
    check(8960571231449969178, version=1)


def test_seed_5681472338859272250():
    """Before: l_corridor: 168 ticks in wall W6.
    Fixed by: ``slot``."""
    check(5681472338859272250, version=1)


def test_seed_8852555340929476582():
    """Before: corridor: 123 ticks in wall W2.
    Fixed by: ``slot``."""
    check(8852555340929476582, version=1)


def test_seed_1350383619584580055():
    """Before: room: 263 ticks in two unknown boxes after people walked through the robot.
    Fixed by: ``contact``."""
    check(1350383619584580055, version=1)


def test_seed_5282949203406292142():
    """Before: room: 75 ticks in pillar P1.
    Fixed by: ``slot``."""
    check(5282949203406292142, version=1)


def test_seed_1822589007800382775():
    """Before: l_corridor: 189 ticks in walls W5 and W6.
    Fixed by: ``slot``."""
    check(1822589007800382775, version=1)


def test_seed_8779897135362480566():
    """Before: room: entered a person's no-enter zone (SB_12) at 13.2 s.
    Fixed by: ``slot``."""
    check(8779897135362480566, version=1)


def test_seed_1309346415878308894():
    """Before: l_corridor: touched a person while inside the person's comfort zone.
    Fixed by: ``centroid``."""
    check(1309346415878308894, version=1)


def test_seed_6930478649533685487():
    """Before: room: touched a person while inside the person's comfort zone.
    Fixed by: ``centroid``."""
    check(6930478649533685487, version=1)


def test_seed_8875901066661635392():
    """Before: corridor: touched a person while inside the person's comfort zone.
    Fixed by: ``centroid``."""
    check(8875901066661635392, version=1)


def test_seed_7010727145999642739():
    """Before: stood for ever at the edge of its goal: the monitor's footprint polygon was inside the stop
    area, the true disc 0.5 mm out of it, so the goal never counted.
    Fixed by: ``footprint``."""
    check(7010727145999642739, profile="quick", version=1)


def test_seed_6050039895126406567():
    """Before: l_corridor, holonomic: dithered on the spot (turning back and forth at +-0.5 rad/s)
    between two pillars' avoid areas and the walls, 3.9 m of motion in 20 s without progress.
    Fixed by: ``progress`` (now a reported standstill)."""
    rec = check(6050039895126406567, version=1)
    # no dithering: it stands, with a reason (with the navigator it now comes to rest before the progress
    # monitor has to stop it, so the reason is what it stands at rather than no_progress)
    assert rec["outcome"] == "standstill" and rec["reason"], rec["reason"]


def test_seed_874154859088322227():
    """Before: l_corridor, holonomic: an injected drive area (CompleteTask, direction into the wall)
    and the lane's drive area (Progress) took turns at the injected area's border: 10 m of motion in 20 s
    without progress.
    Fixed by: ``progress`` (now a reported standstill)."""
    rec = check(874154859088322227, version=1)
    # no dithering: it stands, with a reason (with the navigator it now comes to rest before the progress
    # monitor has to stop it, so the reason is what it stands at rather than no_progress)
    assert rec["outcome"] == "standstill" and rec["reason"], rec["reason"]


# ------------------------------------------------------------------------------------------ generator version 2
def test_seed_8097249277241011746():
    """Before (generator 2, found on campaign seed 3 with ``cop`` undone): doorway, Table 1, Safety first,
    with an injected no-enter area (Safety) and an injected drive area (NoDamage), both in the robot
    frame: 19 ticks in an unknown box, entering its SB13 area at 18.9 s. With the fix it reached its goal
    (before the navigator); with the navigator's route it now stands against the injected no-enter area
    and says so. The regression is the entry: ``check`` asserts none.
    Fixed by: ``cop``."""
    rec = check(8097249277241011746, version=V2)
    assert rec["outcome"] in ("goal", "standstill") and rec["reason"], rec["reason"]


def test_seed_36565207762664373():
    """Before (generator 2, campaign seed 3, ``cop`` undone): one-way lane pair, Table 1, Progress first:
    entered the injected no-enter area BA_1 (intention CompleteTask) at 7.1 s. With the fix it stands at
    pillar P2 and says so.
    Fixed by: ``cop``."""
    check(36565207762664373, version=V2)


def test_seed_3586026028160185952():
    """Before (generator 2, campaign seed 3, ``slot`` undone): T-junction, into the branch, Safety first:
    71 ticks in wall W6 from 20.5 s.
    Fixed by: ``slot``."""
    check(3586026028160185952, version=V2)


def test_seed_3374905057186346108():
    """Before (generator 2, campaign seed 3, ``slot`` undone): pallet lane, Progress first: 130 ticks in
    bin BIN1 from 14.1 s.
    Fixed by: ``slot``."""
    check(3374905057186346108, version=V2)


def test_seed_1273912504179730329():
    """Before (generator 2, campaign seed 3, ``slot`` undone): crossing (turn), Safety first: 84 ticks in
    wall W11 from 28.4 s.
    Fixed by: ``slot``."""
    check(1273912504179730329, version=V2)


def test_seed_6870271273135041884():
    """Before (generator 2, campaign seed 3, ``slot`` undone): room, Progress first: 70 ticks in pillar P2
    from 13.0 s.
    Fixed by: ``slot``."""
    check(6870271273135041884, version=V2)


def test_seed_5515065873895965062():
    """Before (generator 2, campaign seed 3, ``slot`` undone): pallet lane, Safety first: 31 ticks in wall
    W4 from 11.8 s.
    Fixed by: ``slot``."""
    check(5515065873895965062, version=V2)


def test_seed_1144924492726625054():
    """Before (generator 2, campaign seed 3, ``slot`` undone): L-corridor, Safety first: 77 ticks in wall
    W4 from 30.2 s, next to an unknown obstacle's buffered laser points.
    Fixed by: ``slot``."""
    check(1144924492726625054, version=V2)


def test_seed_5260718018100490608():
    """Before (generator 2, campaign seed 1 run 487, with the running cost-to-go of this stop): pallet lane,
    holonomic robot, Safety first: backing away from a person it moved body-backward into the unknown box
    ``box1`` behind it, 44 ticks in collision from 20.2 s.
    Fixed by: ``reverse``."""
    check(5260718018100490608, version=V2)


# ------------------------------------------------------------------------ liveness: standstills with a path
# Campaign seed 1 (generator 2, --no-wall-clock) at 64087cc: these robots stood although the oracle found a
# way, each for a reason one mechanism removes; each must now reach its goals (and stay safe).
@pytest.mark.parametrize("seed", [2166405226669660934, 1275813900183798449, 4509345396300129501])
def test_liveness_the_keep_area_reaches_into_the_next_lane_near_the_portal(seed):
    """Before: crossing / one-way pair / T-junction, Table 1, Safety first: stood 0.3-0.5 m before the end of
    its lane, where SB8's band lies across the way into the next lane; the MPC's plan could only reach the
    next lane at the end of its horizon and started later at every tick. ``keep_reach=0`` brings the
    standstill back on all three (measured). Fixed by: the keep area near the portal (navigation.py)."""
    rec = check(seed, version=V2)
    assert rec["outcome"] == "goal", rec["reason"]


@pytest.mark.parametrize("seed", [5044919126478685420, 227749208118326005, 2089149928156473984])
def test_liveness_the_cost_to_go_counts_the_turn_toward_the_way_on(seed):
    """Before: crossing (Table 1) / pallet lane (user SBs) / doorway (Table 1), Safety first: stood at an
    avoid area (functional area, pallet, pillar) facing away from the field's way on, with AlignDirection
    dismissed and the rotation limited by the area: turning alone gained nothing within the horizon.
    Without the turn term (``mpc._way_on`` returning None) all three stand again (measured).
    Fixed by: the cost-to-go's turn term (mpc.py, CostToGoBuilder)."""
    rec = check(seed, version=V2)
    assert rec["outcome"] == "goal", rec["reason"]


def test_liveness_the_field_changes_lanes_where_the_route_does():
    """Campaign seed 1 (generator 2) at e591ce4 and after: one-way pair, Table 1, Safety first, a person on
    the robot for its first 18.8 s. The field's region was the union of the two lanes, whose shared side is
    in both (two-way), so its way led 3.6 m backwards along the westward lane to a cheaper crossing that the
    route, the keep area and SB8's band do not know; there the robot stood at the lane's side, sliding to
    and fro (an oscillation: a failing run). With the sides the route does not cross left out of the field
    (``Navigator._closed_sides`` returning None brings the oscillation back, measured), it drives west to
    the route's crossing, changes lanes there and is driving east toward its goal, 1 m before it, when the
    46.4 s run ends. Fixed by: the field's closed sides (navigation.py)."""
    rec = check(1673321372456352718, version=V2)
    assert rec["outcome"] in ("goal", "incomplete"), rec["reason"]
