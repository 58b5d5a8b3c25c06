"""Ruckig's minimum synchronised durations for the planner's tests.

Reads a JSON object {"problems": [...], "check": bool} on stdin, each
problem a list of dofs {"p0", "v0", "a0", "p1", "v1", "a1", "vmax", "amax",
"jmax"}; prints a JSON array with, per problem, {"duration_s": T} or
{"error": "..."}. With "check", each answer also has "limit_excess": the
worst excess of Ruckig's own trajectory over its limits, relative to the
limit, sampled at 2,001 points, by the rule the Rust test applies to ours:
a start outside the limits may stay outside until the state is back
inside, every limit holds from then on. Offline calculation (no control cycle), Synchronization.Time (the
default), no minimum duration: the independent checker of
crates/amb-motion/tests/ruckig.rs.
"""
import json
import sys

import ruckig

TOL = 1e-9


def setup(dofs):
    n = len(dofs)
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
    return inp


def limit_excess(traj, dofs):
    worst = 0.0
    inside = [False] * len(dofs)
    n = 2000
    for k in range(n + 1):
        _, vel, acc = traj.at_time(traj.duration * k / n)
        for i, d in enumerate(dofs):
            vm, am, jm = d["vmax"], d["amax"], d["jmax"]
            v, a = vel[i], acc[i]
            if not inside[i]:
                vb = v + a * abs(a) / (2.0 * jm)
                lim_v = vm * (1.0 + TOL) + 1e-12
                lim_a = am * (1.0 + TOL) + 1e-12
                inside[i] = abs(v) <= lim_v and abs(vb) <= lim_v and abs(a) <= lim_a
            if inside[i]:
                worst = max(worst, abs(v) / vm - 1.0, abs(a) / am - 1.0)
    return worst


def solve(dofs, check):
    n = len(dofs)
    otg = ruckig.Ruckig(n)
    traj = ruckig.Trajectory(n)
    try:
        res = otg.calculate(setup(dofs), traj)
    except Exception as e:  # invalid input raises
        return {"error": str(e)}
    if res != ruckig.Result.Working:
        return {"error": str(res)}
    out = {"duration_s": traj.duration}
    if check:
        out["limit_excess"] = limit_excess(traj, dofs)
    return out


def main():
    req = json.load(sys.stdin)
    json.dump([solve(p, req["check"]) for p in req["problems"]], sys.stdout)


if __name__ == "__main__":
    main()
