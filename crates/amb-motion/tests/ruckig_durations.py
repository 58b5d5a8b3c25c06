"""Ruckig's minimum synchronised durations for the planner's tests.

Reads a JSON array of problems on stdin, each a list of dofs
{"p0", "v0", "a0", "p1", "v1", "a1", "vmax", "amax", "jmax"}; prints a JSON
array with, per problem, {"duration_s": T} or {"error": "..."}.
Offline calculation (no control cycle), Synchronization.Time (the
default), no minimum duration: the independent checker of
crates/amb-motion/tests/ruckig.rs.
"""
import json
import sys

import ruckig


def solve(dofs):
    n = len(dofs)
    otg = ruckig.Ruckig(n)
    inp = ruckig.InputParameter(n)
    inp.current_position = [d["p0"] for d in dofs]
    inp.current_velocity = [d["v0"] for d in dofs]
    inp.current_acceleration = [d["a0"] for d in dofs]
    inp.target_position = [d["p1"] for d in dofs]
    inp.target_velocity = [d["v1"] for d in dofs]
    inp.target_acceleration = [d["a1"] for d in dofs]
    inp.max_velocity = [d["vmax"] for d in dofs]
    inp.max_acceleration = [d["amax"] for d in dofs]
    inp.max_jerk = [d["jmax"] for d in dofs]
    traj = ruckig.Trajectory(n)
    try:
        res = otg.calculate(inp, traj)
    except Exception as e:  # invalid input raises
        return {"error": str(e)}
    if res != ruckig.Result.Working:
        return {"error": str(res)}
    return {"duration_s": traj.duration}


def main():
    problems = json.load(sys.stdin)
    json.dump([solve(p) for p in problems], sys.stdout)


if __name__ == "__main__":
    main()
