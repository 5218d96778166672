"""Full-body benchmark: the 11 s walk of design D on TALOS in DART, old path against new.

Runs, side by side in one invocation (each walk in a fresh worker process, interleaved per
scenario), without and with the lateral push of 9 N s (90 N for 0.1 s on the torso at 2 s):

* ``old``: today's path, the package as of ``--old-rev`` (default `OLD_REV`, the tree before the
  fast loop; exported with ``git archive``) with the Python MPC step;
* ``new/python``: this tree's loop with the Python MPC step;
* ``new/c``: this tree's loop with the compiled C step of the dart run's MPC design: the loop
  build of ``mpc.backend = "c"`` (`workbench.codegen.loop`, built once into a temporary cache
  before the runs), whose whole tick is one C call, as the ``controller`` factory of
  `run_fullbody`;
* ``old/c``: the tree of ``--old-rev`` with its own compiled C step (a revision that has the
  loop build, e.g. the tree before a change of the loop: ``--old-rev HEAD~1 --paths
  old/c,new/c``); ``new/c`` is then compared with it (RTF new/c / RTF old/c) instead of
  ``old``.

It prints, per run, whether the walk completes, the real-time factor and the time split
(physics / IK / COM reference / MPC / rest, and what "rest" is made of on the new path), then
the ratios: controller time / physics time, and RTF new / RTF old. The RTF here is simulated
time / (wall time - setup): the loop and the metrics after it, the same definition for every
path. Also the ceiling of RTF new / RTF old that physics leaves: the old run's busy time over
the new run's physics time (the ratio if the new controller cost nothing).

The machine is shared: ``--repeat N`` runs every scenario's paths N times, interleaved, and
prints the median of each ratio over the repetitions (one run of old and new side by side per
repetition); ``--clock cpu`` times every split of every path (the workers' ``time.perf_counter``)
with the process's CPU clock (``time.process_time``) instead of the wall clock, so that the time
other processes hold the core is not counted (the same code and the same definitions otherwise).

    .venv/bin/python benchmarks/bench_fullbody.py            # both scenarios, three paths
    .venv/bin/python benchmarks/bench_fullbody.py --no-push  # nominal only
    .venv/bin/python benchmarks/bench_fullbody.py --paths old,new/c --repeat 3  # medians
    .venv/bin/python benchmarks/bench_fullbody.py --paths new/c --duration 3
    .venv/bin/python benchmarks/bench_fullbody.py --ablation # + the pushed walk with the previous
                                                             #   open-loop COM reference etc.
    .venv/bin/python benchmarks/bench_fullbody.py --boundary # + push boundary (bisection, ~6 min)

Results: benchmarks/results/bench_fullbody.json (or --json PATH), see benchmarks/common.py.
"""

import argparse
import json
import os
import pathlib
import subprocess
import sys
import tempfile

ROOT = pathlib.Path(__file__).resolve().parents[1]
#: the tree before the fast full-body loop (issue 10): "today's path"
OLD_REV = "a565735"
PATHS = ("old", "new/python", "new/c", "old/c")
#: the paths run by default (old/c needs an --old-rev that has the loop build: not OLD_REV)
DEFAULT_PATHS = ("old", "new/python", "new/c")
DESIGN_D = {"name": "D", "mpc.schedule": "table2_3", "mpc.solve_period": 0.002,
            "walk.n_steps": 8, "walk.stride": 0.2, "robot.model": "talos"}
PUSH = {"name": "push9Ns", "pushes": [{"t": 2.0, "force": [0, 90], "duration": 0.1}]}
#: controller variants of the pushed walk (scenario options of workbench.sim.fullbody.OPTIONS)
ABLATION = {
    "open-loop COM reference (previous)": {"com_ref": "feedforward", "zmp_gain": 1e-4},
    "LIPM reference, no sync": {"com_sync_tau": 0.0, "com_vsync_tau": 0.0},
    "synced reference, no eq. (24)": {"zmp_gain": 0.0},
}
#: what "rest" was on the old path (the loop's wall time outside physics, IK + COM reference
#: and MPC), measured with perf_counter splits of its loop (3 s of the walk, us per 1 ms tick)
OLD_REST = """\
"rest" on the old path (perf_counter splits of its loop, us per 1 ms tick, 3 s of the walk):
  fall monitor 64 (getPositions/getVelocities, isfinite, norms, two body transforms),
  ZMP margin 62 (both sole footprints from DART, vstack, hull test every tick),
  contact ZMP 32 (a dict per tick, a contact loop of numpy scalars),
  trace recording 18 (Recorder.record with keyword dicts, fancy-indexed foot rows),
  sensor 16 (deque of arrays, 2-vector numpy ops), walk phase lookup 10 (searchsorted per
  tick), COM 9, foot poses 5, MPC bookkeeping (plan checks, solve log).
The new loop: 2-vectors as floats, one trace row per tick (Python lists, into arrays after the
loop), the phase of every tick looked up before the loop, the ZMP margin computed after the loop
from the recorded sole transforms (same polygon-rebuild rule), the fall check on Python floats,
DART's state read once a tick, the IK without its generic frame loop and numpy's per-call
checks, numpy's BLAS on one thread, every part timed."""


def design():
    from workbench.config import Design
    return Design.from_dict(DESIGN_D, source="benchmarks/bench_fullbody.py")


def scenario_dict(name: str, duration: float | None) -> dict:
    sc = {"nominal": {"name": "nominal"}, "push": PUSH}.get(name)
    if sc is None:
        sc = {**PUSH, **ABLATION[name]}
    return {**sc, **({"duration": duration} if duration else {})}


# ---- worker: one walk, metrics as JSON on the last line of stdout -------------------------
def worker(path: str, scenario: dict, pkg: str | None, clock: str = "wall") -> None:
    import time
    if clock == "cpu":          # before any import of the package under test
        time.perf_counter = time.process_time
    import workbench
    from workbench.config import Scenario
    from workbench.sim.fullbody import run_fullbody
    controller = None
    if path in ("new/c", "old/c"):
        from workbench.codegen.loop import controller_factory
        controller = controller_factory()
    m = run_fullbody(design(), Scenario.from_dict(scenario), controller=controller).metrics
    m["workbench_file"] = workbench.__file__
    print(json.dumps(m, default=str))


def build_loop(out: pathlib.Path) -> str:
    """The loop build of the MPC design a dart run of design D uses, in a cache of its own
    that the workers inherit (built once, before any timed run)."""
    from workbench.codegen import loop_build
    from workbench.codegen.cache import ENV
    from workbench.config import Scenario
    from workbench.sim.fullbody import prepare, resolve_options
    os.environ[ENV] = str(out / "cache")
    d = design()
    S = prepare(d, resolve_options(d, Scenario()))
    loop_build.build_loop(S.design_mpc, S.walk)
    return os.environ[ENV]


def export_old(rev: str, out: pathlib.Path) -> pathlib.Path:
    """The package `workbench` as of rev, exported into out (with its robot models)."""
    dest = out / "old"
    dest.mkdir()
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "workbench", "models"],
                         check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(dest)], input=tar, check=True)
    link = dest / "workbench" / "models"
    if link.is_symlink() or not link.exists():
        link.unlink(missing_ok=True)
        link.symlink_to(dest / "models")
    return dest


def run_worker(path: str, scenario: dict, pkg, old_tree, clock: str = "wall") -> dict:
    env = dict(os.environ)
    if path.startswith("old"):
        # the exported tree first on the path (ahead of any editable install of this tree)
        env["PYTHONPATH"] = os.pathsep.join([str(old_tree), env.get("PYTHONPATH", "")])
    cmd = [sys.executable, __file__, "--worker", path, "--scenario-json", json.dumps(scenario),
           "--clock", clock]
    if pkg:
        cmd += ["--pkg", str(pkg)]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=ROOT)
    if r.returncode != 0:
        raise RuntimeError(f"{path} worker failed:\n{r.stderr[-3000:]}")
    m = json.loads(r.stdout.strip().splitlines()[-1])
    expect = old_tree if path.startswith("old") else ROOT
    if not pathlib.Path(m["workbench_file"]).resolve().is_relative_to(pathlib.Path(expect)):
        raise RuntimeError(f"{path} imported {m['workbench_file']}, not the tree under test")
    return m


# ---- report ------------------------------------------------------------------------------
def split(m: dict) -> dict:
    """Physics, IK, COM reference, MPC, rest [s] of a run (old runs time IK and COM reference
    together: reported as IK)."""
    busy = m["wall_s"] - m["time_setup_s"]
    s = {"physics": m["time_physics_s"], "ik": m["time_ik_s"],
         "com_ref": m.get("time_com_ref_s", 0.0), "mpc": m["time_mpc_s"]}
    s["rest"] = busy - sum(s.values())
    s["controller"] = busy - s["physics"]
    s["rtf"] = m["sim_time_s"] / busy if busy > 0 else float("nan")
    return s


def report(name, m):
    s = split(m)
    print(f"[{name}] fell={m['fell']} reason={m['fall_reason'] or '-'} "
          f"fall_t={m['fall_time_s']} steps={m['steps_completed']}/{m['n_steps']} "
          f"ended_standing={m['ended_standing']} ik_err_max {m['ik_err_max_mm']:.3f} mm")
    print(f"[{name}] sim {m['sim_time_s']:.3f} s, wall {m['wall_s']:.2f} s (setup "
          f"{m['time_setup_s']:.2f} s): RTF {s['rtf']:.2f}")
    com = f"COM ref {s['com_ref']:.2f} s" if "time_com_ref_s" in m else "(COM ref in IK)"
    print(f"[{name}] split: physics {s['physics']:.2f} s, IK {s['ik']:.2f} s, {com}, "
          f"MPC {s['mpc']:.2f} s, rest {s['rest']:.2f} s; controller / physics "
          f"{s['controller'] / s['physics']:.2f}")
    if "time_measure_s" in m:
        print(f"[{name}] rest: measure {m['time_measure_s']:.2f} s, monitor "
              f"{m['time_monitor_s']:.2f} s, sensor+record {m['time_record_s']:.2f} s, "
              f"metrics after the loop {m['time_metrics_s']:.2f} s, untimed "
              f"{m['time_rest_s']:.2f} s")
    print(f"[{name}] CP err rms {m['cp_err_rms_mm']:.1f} mm max {m['cp_err_max_mm']:.1f} mm, "
          f"ZMP track rms {m['zmp_track_rms_mm']:.1f} mm ({m['zmp_track_rms_20ms_mm']:.1f} mm "
          f"on 20 ms averages), ZMP margin min "
          f"{m['zmp_margin_min_mm']:.1f} mm, slip {m['foot_slip_max_mm']:.2f} mm, "
          f"QP median {m['qp_solve_median_us']:.0f} us, solves {m['n_solves']}, "
          f"fallbacks {m['fallback_count']}")


def compare(label: str, res: dict) -> dict:
    """Ratios of one scenario's runs: controller / physics of each, RTF of each over old, and
    the ceiling physics leaves that ratio (old busy time / this path's physics time)."""
    out = {}
    for p, m in res.items():
        old = res.get("old/c" if p == "new/c" and "old/c" in res else "old")
        s = split(m)
        out[p] = {"controller_over_physics": s["controller"] / s["physics"], "rtf": s["rtf"]}
        line = f"[{label}] {p}: controller / physics {s['controller'] / s['physics']:.2f}"
        if old is not None and not p.startswith("old"):
            so = split(old)
            r = s["rtf"] / so["rtf"]
            ceiling = (so["physics"] + so["controller"]) / s["physics"]
            out[p].update(rtf_over_old=r, rtf_over_old_ceiling=ceiling)
            line += (f", RTF {p} / RTF old {r:.3f} (physics-bound ceiling {ceiling:.2f}: "
                     "the ratio if its controller cost nothing)")
        print(line)
    return out


def medians(label: str, reps: list) -> dict:
    """The median of each path's ratios over the repetitions of one scenario."""
    import statistics
    out = {}
    for p in reps[0]:
        out[p] = {k: statistics.median(r[p][k] for r in reps) for k in reps[0][p]}
        keys = ", ".join(f"{k} {v:.3f}" for k, v in out[p].items())
        print(f"[{label}] {p}, median of {len(reps)} runs: {keys}")
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--no-push", action="store_true")
    ap.add_argument("--boundary", action="store_true")
    ap.add_argument("--ablation", action="store_true")
    ap.add_argument("--json", help="results file (default benchmarks/results/bench_fullbody.json)")
    ap.add_argument("--paths", default=",".join(DEFAULT_PATHS),
                    help=f"comma-separated subset of {', '.join(PATHS)}")
    ap.add_argument("--old-rev", default=OLD_REV, help="git revision of the old path")
    ap.add_argument("--duration", type=float, default=None, help="simulated time [s]")
    ap.add_argument("--clock", choices=("wall", "cpu"), default="wall",
                    help="time the splits with the wall clock or the process's CPU clock")
    ap.add_argument("--repeat", type=int, default=1,
                    help="run each scenario's paths this many times, interleaved; medians")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--scenario-json", help=argparse.SUPPRESS)
    ap.add_argument("--pkg", help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.worker:
        return worker(a.worker, json.loads(a.scenario_json), a.pkg, a.clock)
    # not at the top: a worker must not import this tree's package before its own (old trees)
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from common import Results
    paths = [p for p in a.paths.split(",") if p]
    if unknown := set(paths) - set(PATHS):
        ap.error(f"unknown paths {sorted(unknown)}")
    scenarios = ["nominal"] + ([] if a.no_push else ["push"])
    scenarios += list(ABLATION) if a.ablation else []
    results = Results(__file__, a.json)
    out = {}
    with tempfile.TemporaryDirectory(prefix="bench_fullbody_") as tmp:
        tmp = pathlib.Path(tmp)
        old_tree = export_old(a.old_rev, tmp) if any(p.startswith("old") for p in paths) else None
        pkg = build_loop(tmp) if any(p.endswith("/c") for p in paths) else None
        print(OLD_REST)
        for sc in scenarios:
            reps, runs = [], []
            for k in range(a.repeat):
                label = sc if a.repeat == 1 else f"{sc} #{k + 1}"
                res = {}
                for p in paths:
                    res[p] = m = run_worker(p, scenario_dict(sc, a.duration), pkg, old_tree,
                                            a.clock)
                    report(f"{label}, {p}", m)
                runs.append(res)
                reps.append(compare(label, res))
            out[sc] = {"runs": runs[-1], "ratios": reps[-1]}
            if a.repeat > 1:
                out[sc].update(all_runs=runs, all_ratios=reps, median=medians(sc, reps))
    if a.boundary:
        from workbench.study.push_boundary import push_boundary
        # the whole walk: a large push can end in a fall seconds later (-y, 18.75 N s: at 7.9 s)
        for name, u in (("lateral +y", (0, 1)), ("forward +x", (1, 0)), ("lateral -y", (0, -1))):
            b = push_boundary(design(), u, t_push=2.0, duration=0.1, lo=0.0, hi=30.0, tol=0.25,
                              sim_duration=None)
            print(f"[boundary {name}] survives {b['impulse_Ns']} N s, falls at "
                  f"{b.get('fall_impulse_Ns')} N s; runs {b['runs']}")
            out[f"boundary {name}"] = b
    record(results, out, a)
    results.write()


def record(res, out: dict, a) -> None:
    """The runs, the ratios (medians over the repetitions) and the boundaries as tables."""
    from common import sig
    what = (f"design D on TALOS, {a.duration or 11} s of the walk, each walk in its own process, "
            f"{a.clock} clock")
    runs = res.table(f"Every walk: {what}", [
        "scenario", "path", "completed", "RTF", "physics [s]", "IK [s]", "COM ref [s]",
        "MPC [s]", "rest [s]", "controller / physics", "CP err rms [mm]"], notes=[
        "RTF: simulated time / (wall time - setup); controller: the loop's time outside "
        "DART's step; old: the tree of --old-rev with the Python MPC, old/c: with its own C "
        "step."])
    med = ", median of the repetitions" if a.repeat > 1 else ""
    ratios = res.table(f"Ratios per scenario{med}",
                       ["scenario", "path", "controller / physics", "RTF", "RTF / old",
                        "ceiling"], notes=[
        "RTF / old: the real-time factor over the old path's (over old/c's for new/c when "
        "old/c ran); ceiling: the ratio physics leaves (the old run's busy time over this "
        "path's physics time: the ratio if the controller cost nothing)."])
    for sc, o in out.items():
        if sc.startswith("boundary"):
            continue
        for k, rep in enumerate(o.get("all_runs", [o["runs"]])):
            label = sc if a.repeat == 1 else f"{sc} #{k + 1}"
            for p, m in rep.items():
                s = split(m)
                runs.append([label, p, f"{m['steps_completed']}/{m['n_steps']}"
                             + (" fell" if m["fell"] else ""), sig(s["rtf"]),
                             sig(s["physics"]), sig(s["ik"]), sig(s["com_ref"]), sig(s["mpc"]),
                             sig(s["rest"]), sig(s["controller"] / s["physics"]),
                             sig(m["cp_err_rms_mm"])])
        for p, r in o.get("median", o["ratios"]).items():
            ratios.append([sc, p, sig(r["controller_over_physics"]), sig(r["rtf"]),
                           sig(r.get("rtf_over_old")), sig(r.get("rtf_over_old_ceiling"))])
    bounds = [[k.removeprefix("boundary "), b["impulse_Ns"], b.get("fall_impulse_Ns"),
               len(b["runs"]) if isinstance(b["runs"], list) else b["runs"]]
              for k, b in out.items() if k.startswith("boundary")]
    if bounds:
        res.table("Push boundary (bisection, new path)", ["direction", "survives [N s]",
                                                          "falls at [N s]", "runs"], bounds)


if __name__ == "__main__":
    main()
