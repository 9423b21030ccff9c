"""saddle-compare (thesis §4.1, eq. 4.2-4.3; SPEC §7.3) against an independent
computation with scipy.spatial.transform.Rotation on synthetic simulation
CSVs, to 1e-9: mean and final angular distance of the MC1 orientations and
Euclidean distance of the MC1 origins; a hand case (30° about z, 3-4-5 mm);
quaternion sign flips and near-180° distances; the stage conventions (usage
errors exit 2; different time grids, a missing column, a non-number, a
non-unit quaternion or a missing file exit 3 with one message line and no
output); deterministic output.

sim_csv() writes a simulation CSV in the column layout of the shared
formats (also used by test_tabulate.py)."""
import csv
import json
import os
import subprocess
import sys

import numpy as np
from scipy.spatial.transform import Rotation
from checks import check, failures

BIN = os.environ.get("SADDLE_BIN", "build/bin")
SOURCE = os.environ.get("SADDLE_SOURCE", ".")
TMP = os.path.join(os.environ.get("SADDLE_TMP", "/tmp"), "test_compare")


def names(table, col="name"):
    with open(os.path.join(SOURCE, "data", table)) as fp:
        rows = [ln for ln in fp if not ln.lstrip().startswith("#")]
    return [r[col] for r in csv.DictReader(rows)]


LIGAMENTS = names("ligaments.csv")
MUSCLES = names("muscles.csv")

KINEMATIC = ["t_s", "x_mm", "y_mm", "z_mm", "qw", "qx", "qy", "qz", "adduction_deg", "pronation_deg",
             "flexion_deg", "vx_mm_s", "vy_mm_s", "vz_mm_s", "wx_rad_s", "wy_rad_s", "wz_rad_s"]
CONTACT = ["contact_active", "contact_tangent", "contact_area_mm2", "contact_max_pen_mm", "contact_mean_pen_mm",
           "contact_normal_N", "contact_fx_N", "contact_fy_N", "contact_fz_N", "contact_mx_Nmm", "contact_my_Nmm",
           "contact_mz_Nmm", "contact_cop_x_mm", "contact_cop_y_mm", "contact_cop_z_mm"]
LIG_COLS = ["r_mm", "deflection_mm", "force_N"]
MUS_COLS = ["alpha", "r_mm", "strain", "fl", "active_N", "passive_N", "force_N"]
NET = ["net_fx_N", "net_fy_N", "net_fz_N", "net_mx_Nmm", "net_my_Nmm", "net_mz_Nmm"]


def header():
    h = KINEMATIC + CONTACT
    for n in LIGAMENTS:
        h += ["%s_%s" % (n, c) for c in LIG_COLS]
    for n in MUSCLES:
        h += ["%s_%s" % (n, c) for c in MUS_COLS]
    return h + NET


def sim_csv(path, t, pos, quat_wxyz, extra=None, rng=None):
    """A simulation CSV: times t (n), MC1 origins pos (n x 3), orientations
    (n x 4, w x y z); the Euler columns from R(0) R(t)^T = Rx(a) Ry(b) Rz(g);
    columns named in extra (dict name -> n values) as given, all others
    random (rng) or 0. Returns the columns as a dict of arrays."""
    n = len(t)
    cols = {c: (rng.normal(size=n) if rng is not None else np.zeros(n)) for c in header()}
    cols["t_s"] = np.asarray(t, float)
    for k, c in enumerate(["x_mm", "y_mm", "z_mm"]):
        cols[c] = np.asarray(pos, float)[:, k]
    q = np.asarray(quat_wxyz, float)
    for k, c in enumerate(["qw", "qx", "qy", "qz"]):
        cols[c] = q[:, k]
    R = Rotation.from_quat(q[:, [1, 2, 3, 0]])
    e = np.degrees((R[0] * R.inv()).as_euler("XYZ"))
    cols["adduction_deg"], cols["pronation_deg"], cols["flexion_deg"] = e[:, 0], e[:, 1], e[:, 2]
    for k, v in (extra or {}).items():
        if k not in cols:
            raise KeyError(k)
        cols[k] = np.asarray(v, float) * np.ones(n)
    with open(path, "w") as fp:
        fp.write(",".join(header()) + "\n")
        for i in range(n):
            fp.write(",".join("%.9g" % cols[c][i] for c in header()) + "\n")
    return cols


def run(*args):
    return subprocess.run([os.path.join(BIN, "saddle-compare")] + [str(a) for a in args],
                          capture_output=True, text=True)


def path(name):
    return os.path.join(TMP, name)


def expected(fa, fb):
    """Independent eq. 4.2-4.3 from the files as written (scipy, numpy)."""
    A = np.loadtxt(fa, delimiter=",", skiprows=1, ndmin=2)
    B = np.loadtxt(fb, delimiter=",", skiprows=1, ndmin=2)
    Ra = Rotation.from_quat(A[:, [5, 6, 7, 4]])
    Rb = Rotation.from_quat(B[:, [5, 6, 7, 4]])
    da = np.degrees((Ra.inv() * Rb).magnitude())
    de = np.linalg.norm(B[:, 1:4] - A[:, 1:4], axis=1)
    return {"samples": len(A), "d_a_deg": da.mean(), "d_a_final_deg": da[-1], "d_e_mm": de.mean(),
            "d_e_final_mm": de[-1]}


def compare_case(what, fa, fb, tol=1e-9):
    out = path("out.json")
    if os.path.exists(out):
        os.remove(out)
    p = run(fa, fb, out)
    check(p.returncode == 0 and p.stderr == "", "%s: exit 0 (got %d: %s)" % (what, p.returncode, p.stderr.strip()))
    if p.returncode:
        return None
    with open(out) as fp:
        got = json.load(fp)
    want = expected(fa, fb)
    check(list(got) == ["stage", "a", "b", "samples", "complete", "span_s", "d_a_deg", "d_a_final_deg", "d_e_mm",
                        "d_e_final_mm"] and got["complete"] is True and
          got["stage"] == "saddle-compare" and got["a"] == fa and got["b"] == fb,
          "%s: the keys of the shared format, in order" % what)
    check(got["samples"] == want["samples"], "%s: samples %s == %d" % (what, got["samples"], want["samples"]))
    for k in ["d_a_deg", "d_a_final_deg", "d_e_mm", "d_e_final_mm"]:
        check(abs(got[k] - want[k]) <= tol, "%s: %s %.12g vs scipy %.12g (|diff| %.2g <= %g)" %
              (what, k, got[k], want[k], abs(got[k] - want[k]), tol))
    return got


def bad(args, needle, what, code=3):
    out = args[-1] if args else None
    if out and os.path.exists(out):
        os.remove(out)
    p = run(*args)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    ok = p.returncode == code and len(lines) >= 1 and lines[0].startswith("saddle-compare: ") and needle in lines[0]
    if code == 3:
        ok = ok and len(lines) == 1
    ok = ok and not (out and out.endswith(".json") and os.path.exists(out))
    check(ok, "%s: exit %d (got %d), message with %r: %r" % (what, code, p.returncode, needle, p.stderr.strip()[:200]))


def smooth_rotations(rng, t, scale):
    """A smooth random orientation history (w x y z), a random start."""
    c = rng.normal(size=(3, 3)) * scale
    rv = np.outer(t, c[0]) + np.outer(t ** 2, c[1]) + np.outer(np.sin(7 * t), c[2])
    R = Rotation.from_rotvec(rv) * Rotation.random(random_state=int(rng.integers(1 << 30)))
    q = R.as_quat()
    return q[:, [3, 0, 1, 2]]


def main():
    if not os.access(os.path.join(BIN, "saddle-compare"), os.X_OK):
        print("FAIL: saddle-compare is not built in %s" % BIN)
        return 1
    os.makedirs(TMP, exist_ok=True)
    rng = np.random.default_rng(20110)
    t = np.round(np.arange(501) * 1e-3, 9)

    # hand case: b turned 30° about z and moved (3, 4, 0) mm at every sample
    q0 = np.tile([1.0, 0, 0, 0], (len(t), 1))
    qz = np.tile([np.cos(np.radians(15)), 0, 0, np.sin(np.radians(15))], (len(t), 1))
    p0 = np.zeros((len(t), 3))
    sim_csv(path("hand-a.csv"), t, p0, q0)
    sim_csv(path("hand-b.csv"), t, p0 + [3, 4, 0], qz)
    got = compare_case("hand case", path("hand-a.csv"), path("hand-b.csv"))
    if got:
        # (1e-6: the quaternion is printed with 9 digits)
        check(abs(got["d_a_deg"] - 30) < 1e-6 and abs(got["d_e_mm"] - 5) < 1e-9 and
              abs(got["d_a_final_deg"] - 30) < 1e-6 and abs(got["d_e_final_mm"] - 5) < 1e-9,
              "hand case: d_a = 30°, d_e = 5 mm, mean and final (%.9f, %.9f)" % (got["d_a_deg"], got["d_e_mm"]))

    # a flexion-like run and a perturbed one (small distances, as in Tables 4.1-4.3)
    qa = smooth_rotations(rng, t, 0.5)
    pa = np.cumsum(rng.normal(size=(len(t), 3)) * 0.01, axis=0) + [1, 20, -2]
    Ra = Rotation.from_quat(qa[:, [1, 2, 3, 0]])
    pert = Rotation.from_rotvec(np.outer(np.sin(3 * t), rng.normal(size=3)) * 0.02)
    qb = (Ra * pert).as_quat()[:, [3, 0, 1, 2]]
    qb[::3] *= -1                                   # q and -q: the same orientation
    qb[1::7] *= 1 + 1e-4                            # not exactly unit: normalised
    pb = pa + np.outer(t, [0.3, -0.2, 0.5]) + rng.normal(size=(len(t), 3)) * 1e-3
    sim_csv(path("a.csv"), t, pa, qa, rng=rng)
    sim_csv(path("b.csv"), t, pb, qb, rng=rng)
    ab = compare_case("perturbed run", path("a.csv"), path("b.csv"))
    ba = compare_case("perturbed run, swapped", path("b.csv"), path("a.csv"))
    if ab and ba:
        check(all(abs(ab[k] - ba[k]) < 1e-12 for k in ["d_a_deg", "d_e_mm"]), "symmetric in A and B")
    same = compare_case("a run with itself", path("a.csv"), path("a.csv"))
    if same:
        check(same["d_a_deg"] < 1e-6 and same["d_e_mm"] == 0, "a run with itself: distances 0")

    # large distances, up to nearly 180° (eq. 3.40 robust near pi)
    qc = Rotation.random(len(t), random_state=5).as_quat()[:, [3, 0, 1, 2]]
    qd = (Rotation.from_quat(qc[:, [1, 2, 3, 0]]) *
          Rotation.from_rotvec(np.outer(np.linspace(0.5, np.pi - 1e-6, len(t)), [0.6, 0.0, 0.8]))).as_quat()
    sim_csv(path("c.csv"), t, pa, qc)
    sim_csv(path("d.csv"), t, pb, qd[:, [3, 0, 1, 2]])
    big = compare_case("large rotations up to 180°", path("c.csv"), path("d.csv"))
    if big:
        check(big["d_a_final_deg"] > 179.99, "final distance near 180° (%.6f)" % big["d_a_final_deg"])

    # deterministic
    run(path("a.csv"), path("b.csv"), path("det1.json"))
    run(path("a.csv"), path("b.csv"), path("det2.json"))
    with open(path("det1.json"), "rb") as f1, open(path("det2.json"), "rb") as f2:
        check(f1.read() == f2.read(), "deterministic output")

    # --help, usage errors
    p = run("--help")
    check(p.returncode == 0 and "Usage: saddle-compare" in p.stdout and "eq. 4.2" in p.stdout, "--help")
    bad([path("a.csv"), path("b.csv")], "expected A.csv B.csv OUT.json", "two arguments", code=2)
    bad(["--bogus", path("a.csv"), path("b.csv"), path("o.json")], "--bogus", "unknown option", code=2)

    # invalid input data
    sim_csv(path("short.csv"), t[:-1], pb[:-1], qb[:-1])
    bad([path("a.csv"), path("short.csv"), path("o.json")], "time grids differ", "grids of different length")
    # --common-span: a run that stopped early, compared over the times both reached.
    sim_csv(path("stopped.csv"), t[:150], pb[:150], qb[:150])
    sim_csv(path("a150.csv"), t[:150], *[x[:150] for x in (pa, qa)])
    p = run("--common-span", path("a.csv"), path("stopped.csv"), path("span.json"))
    check(p.returncode == 0, "--common-span: exit 0 (%s)" % p.stderr.strip())
    if p.returncode == 0:
        got, want = json.load(open(path("span.json"))), expected(path("a150.csv"), path("stopped.csv"))
        check(got["complete"] is False and got["samples"] == 150 and abs(got["span_s"] - t[149]) < 1e-9,
              "--common-span: complete false, 150 samples, span %.6g s" % got["span_s"])
        for k in ["d_a_deg", "d_a_final_deg", "d_e_mm", "d_e_final_mm"]:
            check(abs(got[k] - want[k]) <= 1e-9, "--common-span: %s %.12g vs scipy over the span %.12g" %
                  (k, got[k], want[k]))
    t2 = t.copy()
    t2[200] += 2e-4
    sim_csv(path("shifted.csv"), t2, pb, qb)
    bad([path("a.csv"), path("shifted.csv"), path("o.json")], "data row 201", "a different time on the grid")
    with open(path("a.csv")) as fp:
        text = fp.read()
    with open(path("noqz.csv"), "w") as fp:
        fp.write(text.replace(",qz,", ",qq,", 1))
    bad([path("a.csv"), path("noqz.csv"), path("o.json")], "no column \"qz\"", "a missing column")
    lines = text.splitlines(True)
    with open(path("nan.csv"), "w") as fp:
        fp.write("".join(lines[:10]) + lines[10].replace(lines[10].split(",")[1], "nan", 1) + "".join(lines[11:]))
    bad([path("nan.csv"), path("a.csv"), path("o.json")], "not a number", "a non-number")
    qn = qa.copy()
    qn[50] *= 1.1
    sim_csv(path("nonunit.csv"), t, pa, qn)
    bad([path("a.csv"), path("nonunit.csv"), path("o.json")], "quaternion norm", "a quaternion of norm 1.1")
    t3 = t.copy()
    t3[10] = t3[9]
    sim_csv(path("repeat.csv"), t3, pa, qa)
    bad([path("repeat.csv"), path("repeat.csv"), path("o.json")], "does not increase", "times that do not increase")
    with open(path("empty.csv"), "w") as fp:
        fp.write(",".join(header()) + "\n")
    bad([path("empty.csv"), path("empty.csv"), path("o.json")], "no data rows", "no rows")
    bad([path("missing.csv"), path("a.csv"), path("o.json")], "missing.csv", "a missing file")

    print("%d failure(s)" % len(failures))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
