"""Read CommonRoad files with commonroad-io and print what it found, as JSON (run by tests/test_commonroad_io.py).

    python read_with_commonroad_io.py FILE...

Runs in a separate interpreter that has commonroad-io (its protobuf pin conflicts with
wandb's, so it cannot share the project's environment).
"""

import json
import sys

from commonroad.common.file_reader import CommonRoadFileReader


def summary(path):
    scenario, problems = CommonRoadFileReader(path).open()
    lanelets = {}
    for ll in scenario.lanelet_network.lanelets:
        lanelets[str(ll.lanelet_id)] = {
            "left": ll.left_vertices.tolist(), "right": ll.right_vertices.tolist(),
            "successors": sorted(ll.successor), "predecessors": sorted(ll.predecessor),
            "adjacent_left": ll.adj_left, "adjacent_right": ll.adj_right,
        }
    obstacles = {}
    for ob in scenario.dynamic_obstacles:
        states = [ob.initial_state] + (list(ob.prediction.trajectory.state_list) if ob.prediction else [])
        obstacles[str(ob.obstacle_id)] = {
            "type": ob.obstacle_type.value, "length": ob.obstacle_shape.length, "width": ob.obstacle_shape.width,
            "time": [int(s.time_step) for s in states],
            "x": [float(s.position[0]) for s in states], "y": [float(s.position[1]) for s in states],
            "yaw": [float(s.orientation) for s in states],
        }
    plans = {}
    for pid, pp in problems.planning_problem_dict.items():
        st = pp.initial_state
        plans[str(pid)] = {"x": float(st.position[0]), "y": float(st.position[1]), "yaw": float(st.orientation),
                           "v": float(st.velocity), "goals": len(pp.goal.state_list)}
    return {"dt": scenario.dt, "lanelets": lanelets, "obstacles": obstacles, "planning_problems": plans}


if __name__ == "__main__":
    print(json.dumps({p: summary(p) for p in sys.argv[1:]}))
