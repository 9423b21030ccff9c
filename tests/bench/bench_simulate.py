"""saddle-simulate benchmarks (issue 6 acceptance 6: at least real time):
flexion (0.5 s), circumduction (4.6 s) and single-APB (0.5 s, a gentle
run) on the phantom (seed 1, with the sample subject's settings of
data/subjects/phantom.json), and flexion on opensim-hand
when its subject is in the source tree; models by the pipeline's own
stages and saddle-equilibrium, built once in SADDLE_TMP/simulate. Runs as
the pipeline runs them (SPEC §7.2 tolerances, a run stops at its first
physiology problem). Per run, medians over up to 3 runs of the wall and
processor time of the integration (the report's wall_s and solver.cpu_s:
the processor time is the steadier on a busy machine), and the run's
simulated time, the ratio simulated / wall time (target >= 1), steps,
error-test failures, residual, Jacobian and contact evaluations, contact
evaluations per second and the contact cache's hit rate.

Peers, each the same run with one setting changed:
- "one-atol-5e-5": one absolute tolerance 5e-5 for every component (in mm
  for lengths: 1000 times the thesis's 5e-5 m), as before the split;
- "partial-elements": the contact's partial-element quadrature on;
- "ida-dq-jacobian": IDA's dense difference quotients for the iteration
  matrix (and IDA's own Newton convergence test);
- "two-threads": --threads 2, the contact's two passes at once (same
  results; its real-time ratio is recorded too).

Where the motion is not physiological the run ends early and the record
names say "partial" with the simulated time reached. Everything
human-readable goes to stderr; stdout carries only records."""
import filecmp
import json
import os
import shutil
import statistics
import subprocess
import sys

import benchlib as B

SRC = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..")
RUNS = min(B.RUNS, 3)
PEERS = (("one-atol-5e-5", ["--atol", "5e-5"]), ("partial-elements", ["--partial-elements", "on"]),
         ("ida-dq-jacobian", ["--jacobian", "dq"]), ("two-threads", ["--threads", "2"]))


def say(*a):
    print(*a, file=sys.stderr, flush=True)


def build_model(work, subject):
    """The subject's model and equilibrium in work/out (None if its input is missing)."""
    subjects, out = os.path.join(work, "subjects"), os.path.join(work, "out")
    if subject == "phantom":
        if not os.path.exists(os.path.join(subjects, "phantom", "reference.nii.gz")):
            subprocess.run([B.exe("phantom"), "--seed", "1", os.path.join(subjects, "phantom")], check=True,
                           stdout=subprocess.DEVNULL)
        # the sample subject's settings, as make all uses them
        sj = os.path.join(subjects, "phantom", "subject.json")
        if not os.path.exists(sj) or not filecmp.cmp(os.path.join(SRC, "data", "subjects", "phantom.json"), sj):
            shutil.copy(os.path.join(SRC, "data", "subjects", "phantom.json"), sj)
    else:
        src = os.path.join(SRC, "subjects", subject)
        if not os.path.exists(os.path.join(src, "reference.nii.gz")):
            return None, None
        os.makedirs(subjects, exist_ok=True)
        if not os.path.exists(os.path.join(subjects, subject)):
            os.symlink(os.path.abspath(src), os.path.join(subjects, subject))
    model = os.path.join(out, subject, "model", "model.json")
    subprocess.run(["make", "--no-print-directory", "-j2", "-f", "pipeline/Makefile", "BIN=" + os.path.abspath(B.BIN),
                    "SUBJECTS=" + subjects, "OUT=" + out, model], cwd=SRC, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL)
    eq = os.path.join(out, subject, "equilibrium.json")
    if not os.path.exists(eq) or os.path.getmtime(eq) < os.path.getmtime(model):
        p = subprocess.run([B.exe("equilibrium"), model, eq], capture_output=True, text=True)
        if p.returncode:
            say("bench_simulate: %s: no static equilibrium, its runs skipped: %s" % (subject, p.stderr.strip()))
            return None, None
    return model, eq


def runs(work, model, eq, name, extra=()):
    """Reports of RUNS runs (exit 0 or 1: a non-physiological run is still timed)."""
    exp = os.path.join(SRC, "data", "experiments", name + ".json")
    reps = []
    for _ in range(RUNS):
        rep = os.path.join(work, "%s%s.json" % (name, "-".join(("",) + tuple(extra))))
        p = subprocess.run([B.exe("simulate"), "--no-progress", "--report", rep, "--equilibrium", eq] + list(extra) +
                           [model, exp, os.path.join(work, name + ".csv")], capture_output=True, text=True)
        if p.returncode not in (0, 1) or not os.path.exists(rep):
            raise SystemExit("saddle-simulate %s failed: %s" % (name, p.stderr))
        reps.append(json.load(open(rep)))
    return reps


def median(reps, key):
    return statistics.median(r["solver"][key] if key in r["solver"] else r[key] for r in reps)


def bench(work, subject, model, eq, name):
    ours = runs(work, model, eq, name)
    peers = {p: runs(work, model, eq, name, opts) for p, opts in PEERS}
    r = ours[0]
    tag = "%s_%s" % (subject.replace("-", "_"), name.replace("-", "_"))
    if not r["complete"]:
        tag += "_partial_%.3gs" % r["sim_s"]
        say("%s %s: the run stops at t = %.3g s: %s" % (subject, name, r["sim_s"],
                                                         "; ".join(r["problems"]) or r.get("failure")))
    wall, cpu = median(ours, "wall_s"), median(ours, "cpu_s")
    for peer, reps in peers.items():
        label = peer
        if reps[0]["sim_s"] != r["sim_s"]:     # a wall time over another span: say so in the record
            label += " (stops at t = %.3g s)" % reps[0]["sim_s"]
        B.record("simulate_%s_wall" % tag, wall, "s", peer=label, peer_value=median(reps, "wall_s"), runs=RUNS)
    B.record("simulate_%s_cpu" % tag, cpu, "s", peer="one-atol-5e-5", peer_value=median(peers["one-atol-5e-5"],
                                                                                       "cpu_s"), runs=RUNS)
    B.record("simulate_%s_simulated_time" % tag, r["sim_s"], "s", runs=1)
    p = peers["one-atol-5e-5"][0]
    B.record("simulate_%s_realtime_ratio" % tag, r["sim_s"] / wall, "simulated s / wall s", peer="one-atol-5e-5",
             peer_value=p["sim_s"] / median(peers["one-atol-5e-5"], "wall_s"), runs=RUNS, higher_is_better=True)
    t2 = peers["two-threads"]
    B.record("simulate_%s_realtime_ratio_two_threads" % tag, r["sim_s"] / median(t2, "wall_s"),
             "simulated s / wall s", peer="one thread", peer_value=r["sim_s"] / wall, runs=RUNS,
             higher_is_better=True)
    for key, unit in (("steps", "steps"), ("error_test_fails", "failures"), ("residual_evals", "evaluations"),
                      ("jacobian_evals", "evaluations"), ("contact_evals", "evaluations")):
        value = r[key] if key in r else r["solver"][key]
        peer_value = p[key] if key in p else p["solver"][key]
        B.record("simulate_%s_%s" % (tag, key), value, unit, peer="one-atol-5e-5", peer_value=peer_value, runs=1)
    B.record("simulate_%s_contact_evals_per_s" % tag, median(ours, "contact_evals_per_s"), "evaluations/s",
             runs=RUNS, higher_is_better=True)
    B.record("simulate_%s_cache_hit_rate" % tag, r["solver"]["cache_hit_rate"], "1", runs=1, higher_is_better=True)


def main():
    for verb in ("simulate", "equilibrium", "assemble", "phantom"):
        if not os.access(B.exe(verb), os.X_OK):
            say("bench_simulate: saddle-%s not built, skipped" % verb)
            return 0
    work = os.path.join(B.TMP, "simulate")
    os.makedirs(work, exist_ok=True)
    model, eq = build_model(work, "phantom")
    for name in ("flexion", "circumduction", "single-APB") if model else ():
        bench(work, "phantom", model, eq, name)
    model, eq = build_model(work, "opensim-hand")
    if model:
        bench(work, "opensim-hand", model, eq, "flexion")
    else:
        say("bench_simulate: no opensim-hand model (subjects/opensim-hand missing or no equilibrium), its run skipped")
    return 0


if __name__ == "__main__":
    sys.exit(main())
