#!/usr/bin/env python3
"""Long horizons and many landmarks: the stage-wise Newton step against its peers (issue 13).

One run prints, side by side, for T-LQG on

* K = 7: the three paper scenarios (their initial paths);
* K = 40, 160, 1000: scenario 1's landmarks and noises, straight-line start, ``r_u = 0.8``
  (the issue's setting; bench_core.py section 3 uses ``r_u = 0.8 * 7 / K`` instead);
* K = 50 with 3 (scenario 1's), 30 and 200 landmarks (seeded, uniform in
  ``[-1.5, 2] x [-0.5, 2.5]``), otherwise the same;

the columns

* ours, stage-wise: ``plan(..., newton="stagewise")``, the O(K) Riccati recursion of
  :mod:`og_planner.core.planning.stagewise` (what ``auto`` takes for K > 24);
* ours, dense: ``newton="dense"``, the ``2K x 2K`` Cholesky (the step before issue 13;
  ``auto`` for K <= 24), stopped at ``--dense-cap`` seconds;
* CasADi + IPOPT single shooting (bench_core.casadi_ipopt: the same variables as ours,
  exact Hessian; the information-form update for more than 3 landmarks) and lifted
  (multiple shooting: ``u_t, x_{t+1}, P^+_{t+1}`` all decision variables, the dynamics and
  the Riccati recursion as equality constraints, a block-banded sparse KKT for MUMPS);
  solve alone and build + solve;

with iterations, the objective ``J(U)`` re-evaluated by our code at each solver's
controls, the peers' relative difference ``(J_peer - J_ours) / J_ours`` (positive: ours is
lower), our peak memory (tracemalloc, a separate run) and the issue's target ratios.  The
machine load (1-min load average) is printed at the start and the end.

Run::

    python bench/bench_long_horizon.py            # full (a few minutes)
    python bench/bench_long_horizon.py --quick    # fewer repeats, dense only to K = 160
"""

from __future__ import annotations

import argparse
import os
import pathlib
import statistics
import sys
import time
import tracemalloc
from typing import Any, Dict, List, Optional, Tuple

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np

_HERE = pathlib.Path(__file__).resolve().parent
_SRC = _HERE.parent / "og_planner"
for _p in (str(_SRC), str(_HERE)):
    if _p not in sys.path:
        sys.path.insert(0, _p)

from bench_core import ca, casadi_ipopt  # noqa: E402
from og_planner.core.planning.objectives import PlanFunctions  # noqa: E402
from og_planner.core.models.problem import PlanningProblem  # noqa: E402
from og_planner.core.models.scenarios import load_scenario  # noqa: E402
from og_planner.core.planning.optimizer import PlanSettings, plan  # noqa: E402
from og_planner.core.planning.riccati import covariance_evolution, rollout  # noqa: E402

SCENARIO_NAMES = ("paper_range_squared", "paper_range", "paper_range_low_noise")


# ----------------------------------------------------------------------------- problems
def long_problem(K: int) -> PlanningProblem:
    """Scenario 1's landmarks and noises, straight-line start, ``r_u = 0.8``."""
    return load_scenario("paper_range_squared").copy(horizon=K, control_bound=0.8,
                                                     initial_controls=None)


def landmark_problem(L: int, K: int = 50, seed: int = 0) -> PlanningProblem:
    """K = 50 with ``L`` landmarks (scenario 1's three for ``L = 3``)."""
    p = long_problem(K)
    if L == 3:
        return p
    rng = np.random.default_rng(seed)
    lms = np.c_[rng.uniform(-1.5, 2.0, L), rng.uniform(-0.5, 2.5, L)]
    return p.copy(landmarks=lms.tolist(), landmark_ids=list(range(L)))


def cases() -> List[Tuple[str, PlanningProblem]]:
    out = [(name, load_scenario(name)) for name in SCENARIO_NAMES]
    out += [(f"K={K}", long_problem(K)) for K in (40, 160, 1000)]
    out += [(f"L={L}", landmark_problem(L)) for L in (3, 30, 200)]
    return out


# ----------------------------------------------------------------------------- lifted peer
def casadi_lifted(problem: PlanningProblem, tol: float = 1e-8,
                  max_iter: int = 3000) -> Dict[str, Any]:
    """CasADi + IPOPT on the lifted (multiple-shooting) T-LQG problem.

    Decision variables ``(u_t, x_{t+1}, P^+_{t+1} coords)`` per stage; equality
    constraints ``x_{t+1} = x_t + u_t`` and ``P^+_{t+1} = (I + P^- J)^{-1} P^-`` with
    ``P^- = P^+_t + Sigma_w``, ``J = sum_i h_i h_i^T / R``; the start is the rollout of our
    start (controls, states, covariances).  Exact Hessian, ``expand=True``, MUMPS.
    """
    from bench_core import _information_update, _violation

    t0 = time.perf_counter()
    K = int(problem.horizon)
    lms = [ca.DM(lm.tolist()) for lm in problem.landmarks]
    Sw = ca.DM(problem.process_noise.tolist())
    rvar = float(problem.measurement_noise)
    U0 = problem.initial_guess()
    motion, obs = problem.motion(), problem.observation()
    X0 = rollout(motion, problem.start_mean, U0)
    P0 = covariance_evolution(motion, obs, X0, U0, problem.initial_covariance,
                              problem.process_noise).P_post

    def J_of(xx):
        J = ca.DM.zeros(2, 2)
        for lm in lms:
            d = xx - lm
            h = d / ca.sqrt(ca.dot(d, d)) if problem.observation_model == "range" else d
            J = J + ca.mtimes(h, h.T)
        return J / rvar

    x = ca.DM(problem.start_mean.tolist())
    P = ca.DM(problem.initial_covariance.tolist())
    w, w0, g, lbg, ubg = [], [], [], [], []
    cost = 0
    ru2, rg2 = float(problem.control_bound) ** 2, float(problem.goal_radius) ** 2
    for t in range(K):
        u, xn, pn = ca.SX.sym(f"u{t}", 2), ca.SX.sym(f"x{t + 1}", 2), ca.SX.sym(f"p{t + 1}", 3)
        w += [u, xn, pn]
        Pt = P0[t + 1]
        w0 += list(U0[t]) + list(X0[t + 1]) + [Pt[0, 0], Pt[1, 1], Pt[0, 1]]
        Pn = _information_update(P + Sw, J_of(xn))
        g += [xn - (x + u), ca.vertcat(pn[0] - Pn[0, 0], pn[1] - Pn[1, 1], pn[2] - Pn[0, 1]),
              ca.dot(u, u)]
        lbg += [0.0] * 5 + [-np.inf]
        ubg += [0.0] * 5 + [ru2]
        cost = cost + pn[0] + pn[1]
        x = xn
        P = ca.vertcat(ca.horzcat(pn[0], pn[2]), ca.horzcat(pn[2], pn[1]))
    dg = x - ca.DM(problem.goal.tolist())
    g.append(ca.dot(dg, dg))
    lbg.append(-np.inf)
    ubg.append(rg2)
    nlp = {"x": ca.vertcat(*w), "f": cost, "g": ca.vertcat(*g)}
    opts = {"expand": True, "print_time": False,
            "ipopt": {"print_level": 0, "tol": tol, "sb": "yes", "max_iter": max_iter}}
    solver = ca.nlpsol("lifted", "ipopt", nlp, opts)
    t_build = time.perf_counter() - t0
    t1 = time.perf_counter()
    sol = solver(x0=w0, lbg=lbg, ubg=ubg)
    t_solve = time.perf_counter() - t1
    st = solver.stats()
    z = np.array(sol["x"]).reshape(K, 7)[:, :2].reshape(-1)
    f = PlanFunctions(problem, "tlqg")
    return {"f": float(f.fun(z)), "z": z, "status": st["return_status"],
            "iterations": int(st["iter_count"]), "time": time.perf_counter() - t0,
            "build": t_build, "solve": t_solve, "viol": _violation(problem, z)}


# ----------------------------------------------------------------------------- ours
def ours(problem: PlanningProblem, newton: str, repeats: int,
         time_limit: Optional[float] = None) -> Dict[str, Any]:
    times, r = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        r = plan(problem, PlanSettings("tlqg", newton=newton, max_iterations=500,
                                       time_limit=time_limit))
        times.append(time.perf_counter() - t0)
    return {"time": statistics.median(times), "r": r, "f": r.objective_value,
            "iterations": r.iterations, "status": r.status}


def peak_memory(problem: PlanningProblem, newton: str) -> float:
    tracemalloc.start()
    try:
        plan(problem, PlanSettings("tlqg", newton=newton, max_iterations=500))
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


# ----------------------------------------------------------------------------- printing
def _t(t: Optional[float]) -> str:
    if t is None:
        return "       -"
    return f"{t * 1e3:7.1f}ms" if t < 10 else f"{t:7.1f}s "


def _st(status: str) -> str:
    """IPOPT's return status in two letters: ok (Solve_Succeeded), mi (Maximum_Iterations...)."""
    return {"Solve_Succeeded": "ok", "Solved_To_Acceptable_Level": "ac",
            "Maximum_Iterations_Exceeded": "mi"}.get(status, status[:2].lower())


def _rel(f_peer: Optional[float], f_ours: float) -> str:
    if f_peer is None:
        return "        -"
    return f"{(f_peer - f_ours) / abs(f_ours):+9.1e}"


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="fewer repeats; dense reference only up to K = 160")
    ap.add_argument("--dense-cap", type=float, default=60.0,
                    help="time limit of the dense reference (s, default 60)")
    ap.add_argument("--no-peers", action="store_true", help="skip CasADi + IPOPT")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    print(f"== Long horizons / many landmarks (T-LQG); load average at start {load0:.2f}"
          f" on {os.cpu_count()} cores")
    run_peers = ca is not None and not args.no_peers
    if ca is None:
        print("   CasADi not installed (pip install casadi==3.8.2): peer columns skipped")
    plan(load_scenario("paper_range"), PlanSettings("tlqg"))  # warm-up (imports, caches)
    hdr = (f"{'case':22s} {'K':>5s} {'L':>4s} | {'stagewise':>9s} {'it':>4s} {'objective':>14s}"
           f" {'peak':>7s} | {'dense':>9s} {'it':>4s} {'rel':>9s} {'peak':>7s}"
           f" | {'SS solve':>9s} {'SS total':>9s} {'it':>4s} {'rel':>9s} st"
           f" | {'lift sol':>9s} {'lift tot':>9s} {'it':>4s} {'rel':>9s} st")
    print(hdr)
    print("-" * len(hdr))
    rows: Dict[str, Dict[str, Any]] = {}
    for name, p in cases():
        K, L = int(p.horizon), int(p.landmarks.shape[0])
        reps = (5 if args.quick else 20) if K <= 7 else (3 if K <= 160 else (1 if args.quick
                                                                              else 3))
        a = ours(p, "stagewise", reps)
        mem_a = peak_memory(p, "stagewise")
        row = {"K": K, "L": L, "stagewise": a, "mem": mem_a}
        line = (f"{name:22s} {K:5d} {L:4d} | {_t(a['time'])} {a['iterations']:4d}"
                f" {a['f']:14.10g} {mem_a / 1e6:6.1f}M |")
        if not (args.quick and K > 160):
            d = ours(p, "dense", reps if K <= 160 else 1, time_limit=args.dense_cap)
            mem_d = peak_memory(p, "dense") if K <= 160 else None
            row["dense"], row["mem_dense"] = d, mem_d
            line += (f" {_t(d['time'])} {d['iterations']:4d} {_rel(d['f'], a['f'])}"
                     f" {'' if mem_d is None else f'{mem_d / 1e6:6.1f}M':>7s}"
                     + ("*" if d["status"] != "converged" else " ") + "|")
        else:
            line += f" {'skipped (--quick)':>32s}  |"
        if run_peers:
            if K <= 160:
                b = casadi_ipopt(p, "tlqg", update="kalman" if L <= 3 else "information")
                row["ss"] = b
                line += (f" {_t(b['solve'])} {_t(b['time'])} {b['iterations']:4d}"
                         f" {_rel(b['f'], a['f'])} {_st(b['status'])} |")
            else:
                line += f" {'not built (dense N x N Hessian)':>37s} |"
            c = casadi_lifted(p)
            row["lifted"] = c
            line += (f" {_t(c['solve'])} {_t(c['time'])} {c['iterations']:4d}"
                     f" {_rel(c['f'], a['f'])} {_st(c['status'])}")
        print(line, flush=True)
        rows[name] = row
    load1 = os.getloadavg()[0]
    print("-" * len(hdr))
    print("   times: median over repeats (K = 7: 20, K <= 160: 3, K = 1000: 3; --quick fewer);"
          " peers one run each; rel = (J_peer - J_ours) / J_ours at each solver's controls;"
          " * = the dense reference did not converge (time cap); st = IPOPT status (ok:"
          " Solve_Succeeded, mi: Maximum_Iterations_Exceeded (3000)); ours converged"
          " everywhere unless said")
    print(f"   load average at end {load1:.2f}")
    _targets(rows, run_peers)
    return 0


def _targets(rows: Dict[str, Dict[str, Any]], run_peers: bool) -> None:
    print("\n== Targets of issue 13 (stage-wise step)")

    def t(name: str) -> float:
        return rows[name]["stagewise"]["time"]

    checks = [
        ("K = 160 <= 0.1 s", t("K=160"), 0.1),
        ("K = 1000 <= 1 s", t("K=1000"), 1.0),
        ("K = 1000 peak memory <= 200 MB", rows["K=1000"]["mem"] / 1e6, 200.0),
        ("K = 1000 / K = 40 total time <= 50", t("K=1000") / t("K=40"), 50.0),
        ("200 landmarks at K = 50 <= 0.5 s", t("L=200"), 0.5),
    ]
    for name, label, bound in (("paper_range_squared", "range^2", 5.0),
                               ("paper_range", "range", 12.0),
                               ("paper_range_low_noise", "low-noise range", 10.0)):
        # plan()'s default at K = 7 is the dense step (newton="auto", K <= 24)
        d = rows[name].get("dense", rows[name]["stagewise"])
        checks.append((f"{label} (K = 7, default = dense) <= {bound:g} ms", d["time"] * 1e3,
                       bound))
    if run_peers and "lifted" in rows["K=160"]:
        ratio = rows["K=160"]["lifted"]["solve"] / t("K=160")
        checks.append(("K = 160: lifted IPOPT solve / ours >= 3", ratio, -3.0))
    for label, value, bound in checks:
        ok = value >= -bound if bound < 0 else value <= bound
        print(f"   {label:42s} {value:10.3f}   {'met' if ok else 'NOT met'}")
    it = {n: rows[n]["stagewise"]["iterations"] for n in ("K=40", "K=1000")}
    per_it = (t("K=1000") / it["K=1000"]) / (t("K=40") / it["K=40"])
    print(f"   per-iteration cost K = 1000 / K = 40: {per_it:.1f} (linear: 25)")


if __name__ == "__main__":
    sys.exit(main())
