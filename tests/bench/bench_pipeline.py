"""Batch scaling of the Make DAG (issue 7): four subjects (three phantom
seeds and the real-anatomy subject when ../shared has it), `make -j1` vs
`make -j2` on the same machine in one run; the ratio is the speed-up."""
import json
import os
import shutil
import subprocess
import time

import benchlib as B

SRC = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))
work = os.path.abspath(os.path.join(B.TMP, "pipeline"))
shutil.rmtree(work, ignore_errors=True)
subjects = os.path.join(work, "subjects")
for seed in (1, 2, 3):
    subprocess.run([B.exe("phantom"), "--seed", str(seed), os.path.join(subjects, "phantom-%d" % seed)],
                   check=True, stdout=subprocess.DEVNULL)
real = os.path.join(B.SHARED, "data", "opensim-hand")
if os.path.isdir(real):
    subprocess.run([os.path.join(SRC, "scripts", "real-subject"), B.BIN, real, os.path.join(subjects, "opensim-hand")],
                   check=True, stdout=subprocess.DEVNULL)
for d in os.listdir(subjects):     # pose runs cut to 20 to keep the bench short; the DAG is the same
    with open(os.path.join(subjects, d, "subject.json"), "w") as f:
        json.dump({"pose": {"runs": 20}}, f)


def run(jobs):
    out = os.path.join(work, "out-j%d" % jobs)
    shutil.rmtree(out, ignore_errors=True)
    t0 = time.perf_counter()
    subprocess.run(["make", "--no-print-directory", "-C", SRC, "-f", "pipeline/Makefile", "-j%d" % jobs,
                    "BIN=" + B.BIN, "SUBJECTS=" + subjects, "OUT=" + out, "results"],
                   check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


t1 = run(1)
t2 = run(2)
n = len(os.listdir(subjects))
B.record("pipeline_%d_subjects_wall_j2" % n, t2, "s", peer="the same DAG with make -j1", peer_value=t1, runs=1)
