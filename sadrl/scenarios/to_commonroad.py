"""sadrl scenarios as CommonRoad scenarios, the way sets are written to disk.

:func:`commonroad_from_scenario` gives what :func:`~sadrl.scenarios.commonroad_write.commonroad_xml`
writes; reading the file back and converting it with
:func:`~sadrl.scenarios.from_commonroad.scenario_from_commonroad` gives the scenario again.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from sadrl.scenarios.commonroad_types import CommonRoadScenario, Goal, Lanelet, Obstacle, PlanningProblem
from sadrl.scenarios.polylines import lane_bounds, polyline_length, project, resample_polyline
from sadrl.scenarios.types import Scenario

__all__ = ["commonroad_from_scenario"]


def commonroad_from_scenario(scen: Scenario, benchmark_id: str = "ZAM_sadrl-1_1_T-1") -> CommonRoadScenario:
    """A sadrl :class:`Scenario` as a CommonRoad scenario (lanelets, obstacles, one planning problem).

    Each lane becomes a lanelet (ids 1..L, adjacent to its neighbours in the same direction), each
    track a dynamic obstacle (ids from 1001), the ego and goal a planning problem (id 2001) whose
    goal position is, per goal lane, the stretch of lane within the goal's interval along the road.
    """
    dt = scen.dt
    lanes = [np.asarray(lane, dtype=np.float64) for lane in scen.lanes]
    widths = [np.broadcast_to(np.asarray(w, dtype=np.float64), (len(lane),)).copy()
              for lane, w in zip(lanes, scen.widths)]
    L = len(lanes)
    lanelets = {}
    for k, (c, w) in enumerate(zip(lanes, widths)):
        left, right = lane_bounds(c, w)
        lanelets[k + 1] = Lanelet(
            id=k + 1, left=left, right=right,
            adjacent_left=(k, True) if k > 0 else None, adjacent_right=(k + 2, True) if k < L - 1 else None)
    obstacles = []
    for n, tr in enumerate(scen.tracks):
        steps = np.arange(tr.start, tr.start + len(tr.x))
        obstacles.append(Obstacle(
            id=1001 + n, type="car", role="dynamic", length=float(tr.length), width=float(tr.width), time=steps,
            x=tr.x.double().numpy(), y=tr.y.double().numpy(), yaw=tr.yaw.double().numpy(), v=tr.v.double().numpy()))
    goal = Goal()
    t_lo, t_hi = scen.goal_time if scen.goal_time is not None else (0.0, scen.horizon * dt)
    goal.time = (max(0, int(np.ceil(t_lo / dt - 1e-9))), int(np.floor(t_hi / dt + 1e-9)))
    if scen.goal_speed is not None and all(np.isfinite(scen.goal_speed)):
        goal.velocity = tuple(float(v) for v in scen.goal_speed)
    if scen.goal_s is not None:
        ref = lanes[scen.ref_lane]
        for k in scen.goal_lanes if scen.goal_lanes is not None else range(L):
            fine = resample_polyline(lanes[k], max(2, int(polyline_length(lanes[k])) + 1))  # about 1 m apart
            w = np.interp(np.linspace(0, 1, len(fine)), np.linspace(0, 1, len(widths[k])), widths[k])
            s, _ = project(ref, fine)
            lo, hi = max(scen.goal_s[0], s[0]), min(scen.goal_s[1], s[-1])
            if hi <= lo:
                continue
            # The stretch from s = lo to s = hi (ends interpolated exactly) and the points between.
            inner = (s > lo) & (s < hi)
            at = np.concatenate(([lo], s[inner], [hi]))
            pts = np.stack([np.interp(at, s, fine[:, 0]), np.interp(at, s, fine[:, 1])], 1)
            left, right = lane_bounds(pts, np.interp(at, s, w))
            goal.polygons.append(np.concatenate([left, right[::-1]]))
    x, y, yaw, v = scen.ego
    problem = PlanningProblem(id=2001, time=0, x=float(x), y=float(y), yaw=float(yaw), v=float(v), goals=[goal])
    return CommonRoadScenario(path=Path(f"{benchmark_id}.xml"), version="2020a", benchmark_id=benchmark_id, dt=dt,
                              lanelets=lanelets, obstacles=obstacles, planning_problems=[problem])
