#!/usr/bin/env python3
"""Benchmark of the og_planner planning core against two peers (one run, printed tables).

Sections
--------
1. Paper scenarios (Section V, K = 7) x objectives (T-LQG = Problem 3,
   OG condition number = Problem 2): our ``plan()`` (median wall time over
   ``--repeats`` >= 20 solves, problem -> solution) versus

   (a) SLSQP from the same start with finite-difference gradients
       (scipy's 2-point default for the objective and the constraints,
       same scaled objective and tolerance as ours);
   (b) CasADi + IPOPT: single shooting on u, the Riccati recursion built
       symbolically (SX), ``expand=True``, exact Hessian (IPOPT default);
       build + solve are timed together because every planning request is
       a new problem.

2. Objective + gradient time (T-LQG, adjoint) for K = 7, 50, 200, 1000 and
   the ratio K1000 / K50 (linear scaling would give 20).

3. A K = 160 T-LQG problem: scenario 1's landmarks and noises, straight-line
   start, and ``r_u = 0.8 * 7 / 160 = 0.035`` so that ``K r_u = 5.6 m`` is the
   same reach as the paper's K = 7 setting (the goal, 2.80 m away, stays
   reachable with the same slack).  Same peers.

4. Robustness beyond the three scenarios: ``--random`` (default 150) seeded
   random T-LQG problems (K = 7; the three scenarios' models and noises in
   turn, 1-3 landmarks uniform in [-1.5, 1] x [-0.5, 2.5], start jittered by
   N(0, 0.2^2), straight-line start).  Ours, ours without the second-order
   correction (ablation), and CasADi+IPOPT: statuses, iterations, time, and
   objectives against IPOPT's.  The solver was developed against such a set,
   not against the three scenarios.

Objectives are compared at the peers' own solutions; IPOPT's default
``bound_relax_factor`` lets it end slightly outside ``||u|| <= r_u``, so the
peers' constraint violations (squared form) are printed too.

Run::

    python bench/bench_core.py            # full run (a few minutes on 2 cores)
    python bench/bench_core.py --quick    # fewer repeats, no FD peer at K = 160

``casadi`` is optional (``pip install casadi==3.8.2``); without it the IPOPT
columns print a skip line.
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import statistics
import sys
import time
import warnings
from typing import Any, Callable, Dict, List, Optional

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # tiny matrices: BLAS threads only add noise

import numpy as np
import scipy.optimize

_SRC = pathlib.Path(__file__).resolve().parents[1] / "og_planner"
if _SRC.is_dir() and str(_SRC) not in sys.path:
    sys.path.insert(0, str(_SRC))

from og_planner.core.models.scenarios import PAPER_SCENARIOS, load_scenario  # noqa: E402
from og_planner.core.planning.objectives import PlanFunctions  # noqa: E402
from og_planner.core.models.problem import PlanningProblem  # noqa: E402
from og_planner.core.planning.optimizer import PlanSettings, plan  # noqa: E402

try:  # benchmark-only dependency
    import casadi as ca
except ImportError:  # pragma: no cover
    ca = None


# ----------------------------------------------------------------------------- helpers
def _median_time(fn: Callable[[], Any], repeats: int) -> tuple:
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _violation(problem: PlanningProblem, z: np.ndarray) -> float:
    f = PlanFunctions(problem, "tlqg")
    return float(max(0.0, -f.constraints(np.asarray(z, dtype=float)).min()))


def _fmt_t(t: Optional[float]) -> str:
    if t is None or not math.isfinite(t):
        return "n/a"
    return f"{t * 1e3:9.2f} ms" if t < 10 else f"{t:9.2f} s "


# ----------------------------------------------------------------------------- peers
def fd_slsqp(problem: PlanningProblem, objective: str, measure: Optional[str], maxiter: int = 500,
             tol: float = 1e-10, time_cap: Optional[float] = None) -> Dict[str, Any]:
    """SLSQP with finite-difference gradients (objective and constraints)."""
    t0 = time.perf_counter()
    problem.validate()
    f = PlanFunctions(problem, objective, measure)
    z0 = problem.initial_guess().reshape(-1)
    scale = max(abs(f.fun(z0)), 1e-12)
    stop = {"hit": False}

    def fun(z):
        if time_cap is not None and time.perf_counter() - t0 > time_cap:
            stop["hit"] = True
            raise StopIteration
        return f.fun(z) / scale

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            res = scipy.optimize.minimize(fun, z0, method="SLSQP",
                                          constraints=[{"type": "ineq", "fun": f.constraints}],
                                          options={"maxiter": maxiter, "ftol": tol})
            z, status, nit = res.x, ("converged" if res.success else f"mode {res.status}"), res.nit
        except StopIteration:
            z, status, nit = z0, "time cap", -1
    return {"f": f.fun(z), "z": z, "status": status, "iterations": nit,
            "time": time.perf_counter() - t0, "viol": _violation(problem, z)}


def casadi_ipopt(problem: PlanningProblem, objective: str, tol: float = 1e-8,
                 strict: bool = False, update: str = "kalman",
                 max_iter: int = 3000) -> Dict[str, Any]:
    """CasADi + IPOPT, single shooting, symbolic Riccati, expand=True, exact Hessian.

    Build (symbolic graph, derivatives, solver creation) and solve are both timed
    (``time`` is both, ``build`` the first, ``solve`` the second).
    ``strict=True`` sets ``bound_relax_factor = 0`` so that IPOPT's answer is
    exactly feasible (its default relaxes ``g <= ubg`` by 1e-8), for comparing
    objective values at equal feasibility.  ``update="information"`` writes the T-LQG
    update as ``P^+ = (I + P^- J)^{-1} P^-`` with ``J = sum_i h_i h_i^T / R_i`` (a 2 x 2
    inverse; the ``L x L`` symbolic inverse of the Kalman form does not build for hundreds
    of landmarks).
    """
    t0 = time.perf_counter()
    K, L = int(problem.horizon), problem.landmarks.shape[0]
    U = ca.SX.sym("U", 2 * K)
    x = ca.DM(problem.start_mean.tolist())
    P = ca.DM(problem.initial_covariance.tolist())
    Sw = ca.DM(problem.process_noise.tolist())
    Rm = float(problem.measurement_noise) * ca.DM.eye(L)
    lms = [ca.DM(lm.tolist()) for lm in problem.landmarks]

    def Hof(xx):
        rows = []
        for lm in lms:
            d = xx - lm
            if problem.observation_model == "range":
                rows.append((d / ca.sqrt(ca.dot(d, d))).T)
            elif problem.observation_model == "range_squared":
                rows.append(d.T)
            else:
                r2 = ca.dot(d, d)
                rows.append(ca.horzcat(-d[1], d[0]) / r2)
        return ca.vertcat(*rows)

    cost = 0
    Q = ca.mtimes(Hof(x).T, Hof(x))
    g = []
    for t in range(K):
        u = U[2 * t: 2 * t + 2]
        x = x + u
        g.append(ca.dot(u, u))
        H = Hof(x)
        if objective == "tlqg" and update == "information":
            P = _information_update(P + Sw, ca.mtimes(H.T, H) / float(problem.measurement_noise))
            cost = cost + ca.trace(P)
        elif objective == "tlqg":
            Pm = P + Sw
            S = ca.mtimes([H, Pm, H.T]) + Rm
            Kg = ca.mtimes([Pm, H.T, ca.inv(S)])
            P = ca.mtimes(ca.DM.eye(2) - ca.mtimes(Kg, H), Pm)
            cost = cost + ca.trace(P)
        else:
            Q = Q + ca.mtimes(H.T, H)
    if objective == "og":  # condition number of the 2x2 Gramian, closed-form eigenvalues
        a, b, c = Q[0, 0], Q[1, 1], Q[0, 1]
        mid, rad = (a + b) / 2, ca.sqrt(((a - b) / 2) ** 2 + c**2)
        cost = (mid + rad) / (mid - rad)
    dg = x - ca.DM(problem.goal.tolist())
    g.append(ca.dot(dg, dg))
    nlp = {"x": U, "f": cost, "g": ca.vertcat(*g)}
    ipopt_opts = {"print_level": 0, "tol": tol, "sb": "yes", "max_iter": max_iter}
    if strict:
        ipopt_opts["bound_relax_factor"] = 0.0
    opts = {"expand": True, "print_time": False, "ipopt": ipopt_opts}
    solver = ca.nlpsol("peer", "ipopt", nlp, opts)
    t_build = time.perf_counter() - t0
    ubg = [float(problem.control_bound) ** 2] * K + [float(problem.goal_radius) ** 2]
    t1 = time.perf_counter()
    sol = solver(x0=problem.initial_guess().reshape(-1).tolist(), lbg=-np.inf, ubg=ubg)
    t_solve = time.perf_counter() - t1
    st = solver.stats()
    z = np.array(sol["x"]).reshape(-1)
    f = PlanFunctions(problem, objective, "condition_number" if objective == "og" else None)
    return {"f": float(f.fun(z)), "f_peer": float(sol["f"]), "z": z, "status": st["return_status"],
            "iterations": int(st["iter_count"]), "time": time.perf_counter() - t0, "build": t_build,
            "solve": t_solve, "viol": _violation(problem, z)}


def _information_update(Pm: Any, J: Any) -> Any:
    """``(I + P^- J)^{-1} P^-`` for 2 x 2 CasADi matrices (closed-form inverse)."""
    A = ca.DM.eye(2) + ca.mtimes(Pm, J)
    det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
    Ainv = ca.vertcat(ca.horzcat(A[1, 1], -A[0, 1]), ca.horzcat(-A[1, 0], A[0, 0])) / det
    P = ca.mtimes(Ainv, Pm)
    return (P + P.T) / 2


# ----------------------------------------------------------------------------- sections
def section_scenarios(repeats: int, peer_repeats: int) -> List[Dict[str, Any]]:
    print("\n== 1. Paper scenarios (K = 7): ours vs (a) FD-SLSQP and (b) CasADi+IPOPT"
          " (build+solve)")
    hdr = (f"{'scenario':22s} {'obj':5s} | {'ours: status':13s} {'it':>4s} {'objective':>14s}"
           f" {'median':>12s} |"
           f" {'FD-SLSQP: st':13s} {'it':>4s} {'objective':>14s} {'median':>12s} {'x':>6s} |"
           f" {'IPOPT: status':16s} {'it':>4s} {'objective':>14s} {'viol':>8s} {'median':>12s}"
           f" {'x':>6s} {'obj<=peer':>9s} |"
           f" {'IPOPT strict obj':>16s} {'obj<=strict':>11s}")
    print(hdr)
    print("-" * len(hdr))
    rows = []
    for name in PAPER_SCENARIOS:
        p = load_scenario(name)
        for obj, meas in (("tlqg", None), ("og", "condition_number")):
            plan(p, PlanSettings(obj, meas))  # warm-up
            t_ours, r = _median_time(lambda: plan(p, PlanSettings(obj, meas)), repeats)
            t_fd, a = _median_time(lambda: fd_slsqp(p, obj, meas), peer_repeats)
            line = (f"{name:22s} {obj:5s} | {r.status:13s} {r.iterations:4d}"
                    f" {r.objective_value:14.10g} {_fmt_t(t_ours)} |"
                    f" {a['status'][:13]:13s} {a['iterations']:4d} {a['f']:14.10g} {_fmt_t(t_fd)}"
                    f" {t_fd / t_ours:6.1f} |")
            row = {"scenario": name, "objective": obj, "ours": r, "t_ours": t_ours, "fd": a,
                   "t_fd": t_fd}
            if ca is not None:
                t_ip, b = _median_time(lambda: casadi_ipopt(p, obj), peer_repeats)
                ok = r.objective_value <= b["f"] * (1 + 1e-6) + 1e-15
                line += (f" {b['status'][:16]:16s} {b['iterations']:4d} {b['f']:14.10g}"
                         f" {b['viol']:8.1e} {_fmt_t(t_ip)}"
                         f" {t_ip / t_ours:6.1f} {'yes' if ok else 'NO':>9s}")
                c = casadi_ipopt(p, obj, strict=True)
                ok_s = r.objective_value <= c["f"] * (1 + 1e-6) + 1e-15
                line += f" | {c['f']:16.10g} {'yes' if ok_s else 'NO':>11s}"
                row.update(ipopt=b, t_ipopt=t_ip, obj_ok=ok, ipopt_strict=c, obj_ok_strict=ok_s)
            else:
                line += " casadi not installed: IPOPT peer skipped"
            print(line)
            rows.append(row)
    print(f"(ours: median of {repeats} solves; peers: median of {peer_repeats};"
          " 'x' = peer time / our time;"
          " 'obj<=peer': ours <= peer * (1 + 1e-6);"
          " 'strict' = IPOPT with bound_relax_factor = 0, one run)")
    return rows


def section_scaling(reps: Dict[int, int]) -> Dict[int, float]:
    print("\n== 2. Objective + gradient time (T-LQG, adjoint), scenario 1 landmarks/noises,"
          " straight line")
    out = {}
    base = load_scenario("paper_range_squared")
    for K, n in reps.items():
        p = base.copy(horizon=K, initial_controls=None)
        f = PlanFunctions(p, "tlqg")
        z = p.initial_guess().reshape(-1)

        def fg():
            f._z = None  # force a fresh forward + adjoint pass
            f._grad_z = None
            return f.fun_and_grad(z)

        fg()
        t, _ = _median_time(fg, n)
        out[K] = t
        print(f"   K = {K:5d}: {t * 1e6:10.1f} us   ({t / K * 1e6:6.2f} us per step,"
              f" median of {n})")
    print(f"   ratio K1000 / K50 = {out[1000] / out[50]:.1f}  (target <= 25; linear = 20)")
    return out


def section_k160(run_fd: bool, fd_cap: float) -> Dict[str, Any]:
    print("\n== 3. K = 160 T-LQG (scenario 1 landmarks/noises, r_u = 0.8*7/160 = 0.035,"
          " straight-line start)")
    p = load_scenario("paper_range_squared").copy(horizon=160, control_bound=0.8 * 7 / 160,
                                                  initial_controls=None)
    plan(p, PlanSettings("tlqg", max_iterations=500))  # warm-up
    t_ours, r = _median_time(lambda: plan(p, PlanSettings("tlqg", max_iterations=500)), 3)
    print(f"   ours (interior point, exact Hessian): {r.status:10s} it {r.iterations:4d}"
          f" objective {r.objective_value:.10g}"
          f"  viol {r.constraint_violation:.1e}  time {_fmt_t(t_ours)} (median of 3)")
    t0 = time.perf_counter()
    s = plan(p, PlanSettings("tlqg", max_iterations=2000, method="slsqp"))
    t_s = time.perf_counter() - t0
    print(f"   ours, SLSQP + exact gradients       : {s.status:10s} it {s.iterations:4d}"
          f" objective {s.objective_value:.10g}"
          f"  viol {s.constraint_violation:.1e}  time {_fmt_t(t_s)}")
    res = {"ours": r, "t_ours": t_ours}
    if run_fd:
        a = fd_slsqp(p, "tlqg", None, maxiter=2000, time_cap=fd_cap)
        print(f"   (a) FD-SLSQP                        : {a['status']:10s} it {a['iterations']:4d}"
              f" objective {a['f']:.10g}"
              f"  viol {a['viol']:.1e}  time {_fmt_t(a['time'])}  (x{a['time'] / t_ours:.0f})"
              + (f"  [stopped at the {fd_cap:.0f} s cap]" if a["status"] == "time cap" else ""))
        res["fd"] = a
    else:
        print("   (a) FD-SLSQP                        : skipped (--quick)")
    if ca is not None:
        b = casadi_ipopt(p, "tlqg")
        print(f"   (b) CasADi+IPOPT                    : {b['status'][:10]:10s}"
              f" it {b['iterations']:4d} objective {b['f']:.10g}"
              f"  viol {b['viol']:.1e}  time {_fmt_t(b['time'])}"
              f" (build {_fmt_t(b['build']).strip()})"
              f"  (x{b['time'] / t_ours:.0f})")
        rel = (r.objective_value - b["f"]) / abs(b["f"])
        print(f"   ours - IPOPT: {rel:+.2e} relative (IPOPT's point violates the squared"
              f" constraints by {b['viol']:.1e};"
              f" ours by {r.constraint_violation:.1e})")
        c = casadi_ipopt(p, "tlqg", strict=True)
        rel_s = (r.objective_value - c["f"]) / abs(c["f"])
        print(f"   (b') CasADi+IPOPT, bound_relax_factor=0: {c['status'][:10]:10s}"
              f" it {c['iterations']:4d} objective"
              f" {c['f']:.10g}  viol {c['viol']:.1e}  time {_fmt_t(c['time'])};"
              f" ours - strict IPOPT: {rel_s:+.2e} relative")
        res["ipopt"], res["ipopt_strict"] = b, c
    else:
        print("   (b) CasADi+IPOPT: skipped (casadi not installed: pip install casadi==3.8.2)")
    return res


def random_problems(n: int, seed: int = 1) -> List[PlanningProblem]:
    """``n`` seeded random T-LQG problems around the paper's scenarios (see section 4)."""
    rng = np.random.default_rng(seed)
    bases = [load_scenario(name) for name in PAPER_SCENARIOS]
    out = []
    while len(out) < n:
        b = bases[len(out) % len(bases)]
        lm = rng.uniform([-1.5, -0.5], [1.0, 2.5], size=(int(rng.integers(1, 4)), 2))
        p = b.copy(landmarks=lm.tolist(), landmark_ids=list(range(len(lm))),
                   start_mean=(b.start_mean + rng.normal(0.0, 0.2, 2)).tolist(),
                   initial_controls=None, name=f"random{len(out)}")
        try:
            p.validate()
        except ValueError:
            continue  # e.g. a start on a landmark
        out.append(p)
    return out


def section_random(n: int) -> Dict[str, Any]:
    print(f"\n== 4. Robustness: {n} seeded random T-LQG problems (K = 7, see the module docstring)")
    import dataclasses
    from unittest import mock

    from og_planner.core.planning.ipm import ipm_minimize

    probs = random_problems(n)
    solvers: Dict[str, Callable[[PlanningProblem], Dict[str, Any]]] = {}

    def ours(p: PlanningProblem) -> Dict[str, Any]:
        t0 = time.perf_counter()
        r = plan(p, PlanSettings("tlqg"))
        t = time.perf_counter() - t0
        gap = float(np.linalg.norm(np.asarray(r.states)[:, None, :2] - p.landmarks[None],
                                   axis=2).min())
        return {"status": r.status, "iterations": r.iterations, "f": r.objective_value,
                "time": t, "gap": gap}

    def ours_no_soc(p: PlanningProblem) -> Dict[str, Any]:
        def no_soc(*a: Any, **k: Any) -> Any:  # ablation: the same solver, correction off
            return ipm_minimize(*a[:6], dataclasses.replace(a[6], second_order_correction=False),
                                **k)

        # patched where the optimizer looks the name up
        with mock.patch("og_planner.core.planning.optimizer.ipm_minimize", no_soc):
            return ours(p)

    def ipopt(p: PlanningProblem) -> Dict[str, Any]:
        b = casadi_ipopt(p, "tlqg")
        ok = b["status"] in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        return {"status": "converged" if ok else b["status"], "iterations": b["iterations"],
                "f": b["f"], "time": b["time"]}

    solvers["ours"] = ours
    solvers["ours, no 2nd-order corr."] = ours_no_soc
    if ca is not None:
        solvers["CasADi+IPOPT"] = ipopt
    results = {name: [fn(p) for p in probs] for name, fn in solvers.items()}
    print(f"   {'solver':26s} {'converged':>9s} {'it median':>9s} {'it mean':>8s} {'it max':>6s}"
          f" {'time median':>12s}"
          f" {'time total':>11s}")
    for name, rows in results.items():
        its = [r["iterations"] for r in rows]
        ts = [r["time"] for r in rows]
        conv = sum(r["status"] == "converged" for r in rows)
        print(f"   {name:26s} {conv:5d}/{len(rows):<3d} {statistics.median(its):9.0f}"
              f" {statistics.mean(its):8.1f}"
              f" {max(its):6d} {_fmt_t(statistics.median(ts))} {_fmt_t(sum(ts))}")
    for name in ("ours", "ours, no 2nd-order corr."):
        gaps = [f"{r['gap']:.1e}" for r in results[name] if r["status"] != "converged"]
        if gaps:
            print(f"   {name!r} not converged on {len(gaps)}: closest approach of the path to a"
                  f" landmark {', '.join(gaps)} m"
                  " (range Jacobian curvature ~ 1/r)")
    if "CasADi+IPOPT" in results:
        for name in ("ours", "ours, no 2nd-order corr."):
            lower = same = higher = 0
            for a, b in zip(results[name], results["CasADi+IPOPT"]):
                rel = (a["f"] - b["f"]) / abs(b["f"])
                if rel < -1e-6:
                    lower += 1
                elif rel > 1e-6:
                    higher += 1
                else:
                    same += 1
            print(f"   objective of {name!r} vs IPOPT's (relative 1e-6): {lower} lower,"
                  f" {same} equal, {higher} higher"
                  " (different local optima of a nonconvex problem)")
    return results


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=20, help="repeats for our solves (default 20)")
    ap.add_argument("--peer-repeats", type=int, default=None,
                    help="repeats for the peers (default = --repeats)")
    ap.add_argument("--quick", action="store_true", help="5 repeats, no FD peer at K = 160")
    ap.add_argument("--fd-cap", type=float, default=180.0,
                    help="time cap for FD-SLSQP at K = 160 (s)")
    ap.add_argument("--random", type=int, default=None,
                    help="random problems in section 4 (default 150; --quick 30)")
    args = ap.parse_args(argv)
    repeats = 5 if args.quick else max(20, args.repeats)
    peer_repeats = args.peer_repeats or (3 if args.quick else repeats)
    print(f"og_planner core benchmark  (numpy {np.__version__}, scipy {scipy.__version__}, "
          f"casadi {'n/a' if ca is None else ca.__version__}, {os.cpu_count()} cores)")
    if ca is None:
        print("casadi not installed: IPOPT peer columns are skipped (pip install casadi==3.8.2)")
    section_scenarios(repeats, peer_repeats)
    section_scaling({7: 2000, 50: 500, 200: 200, 1000: 50})
    section_k160(not args.quick, args.fd_cap)
    section_random(args.random if args.random is not None else (30 if args.quick else 150))
    return 0


if __name__ == "__main__":
    sys.exit(main())
