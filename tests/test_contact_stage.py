"""saddle-contact as a stage (SPEC §8 conventions, issue 5 acceptance 7):
--help with defaults, usage errors (exit 2), bad input (exit 3 with one
line "saddle-contact: <file>: <what>" and no report: a pose that is not
rigid, a mesh without faces, a surface over 1 m across, non-finite
coordinates, a missing file), and on good input every output of SPEC §6.1
in the JSON, the flat-patch values c A delta and -2h c A ln(1 - delta/2h),
the report file, deterministic output and the --repeat timing."""
import json
import math
import os
import subprocess
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "peers"))
import contact_phantom as cp  # noqa: E402
import surface_tools as st  # noqa: E402
from checks import check, summary  # noqa: E402

TMP = os.path.join(os.environ.get("SADDLE_TMP", "/tmp"), "test_contact_stage")
os.makedirs(TMP, exist_ok=True)
EXE = cp.exe("saddle-contact")


def path(name):
    return os.path.join(TMP, name)


def run(*args):
    return subprocess.run([EXE] + [str(a) for a in args], capture_output=True, text=True)


def grid(n, size, z, up):
    """Flat square patch [-size/2, size/2]^2 at height z, n x n cells; normal +z (up) or -z."""
    xs = np.linspace(-size / 2, size / 2, n + 1)
    X, Y = np.meshgrid(xs, xs, indexing="xy")
    v = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, z)])
    f = []
    for j in range(n):
        for i in range(n):
            a = j * (n + 1) + i
            b, c, d = a + 1, a + n + 2, a + n + 1
            f += [(a, b, c), (a, c, d)] if up else [(a, c, b), (a, d, c)]
    return v, np.array(f)


def bad(args, needle, what, report=True):
    rep = path("bad-report.json")
    if os.path.exists(rep):
        os.remove(rep)
    p = run(*((["--report", rep] if report else []) + list(args)))
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    ok = p.returncode == 3 and len(lines) == 1 and lines[0].startswith("saddle-contact: ") and needle in lines[0]
    ok = ok and not os.path.exists(rep) and p.stdout == ""
    check(ok, "%s: exit 3 (got %d), one line with %r: %r" % (what, p.returncode, needle, p.stderr.strip()[:200]))


def main():
    if not os.access(EXE, os.X_OK):
        print("FAIL: %s is not built" % EXE)
        return 1
    c, h = cp.C, cp.H_MM
    # inputs: MC1 patch (normal -z) over a TZ patch (normal +z), both 10 x 10 mm
    vm, fm = grid(25, 10.0, 0.0, False)
    vt, ft = grid(19, 10.0, 0.0, True)
    st.write_ply(path("mc1.ply"), vm, fm)
    st.write_ply(path("tz.ply"), vt, ft)
    d = 0.3
    cp.write_pose(path("pose.json"), cp.rigid(np.eye(3), (0, 0, -d)))

    # --help
    p = run("--help")
    check(p.returncode == 0 and "Usage: saddle-contact" in p.stdout and "[nonlinear]" in p.stdout and
          "[two-pass]" in p.stdout and "[0.05]" in p.stdout, "--help: exit 0, usage and defaults")
    # usage errors
    for args, what in ((["--frobnicate", path("mc1.ply"), path("tz.ply"), path("pose.json")], "unknown option"),
                       ([path("mc1.ply"), path("tz.ply")], "two arguments"),
                       (["--law", "cubic", path("mc1.ply"), path("tz.ply"), path("pose.json")], "bad --law"),
                       (["--mode", "three-pass", path("mc1.ply"), path("tz.ply"), path("pose.json")], "bad --mode"),
                       (["--friction", "-1", path("mc1.ply"), path("tz.ply"), path("pose.json")], "negative friction"),
                       (["--repeat", "x", path("mc1.ply"), path("tz.ply"), path("pose.json")], "bad --repeat")):
        p = run(*args)
        check(p.returncode == 2 and p.stderr.startswith("saddle-contact: "), "usage error (%s): exit 2, got %d" %
              (what, p.returncode))

    # bad data
    M = cp.rigid(np.eye(3), (0, 0, -d))
    S = M.copy()
    S[:3, :3] *= 1.01
    cp.write_pose(path("scaled.json"), S)
    bad([path("mc1.ply"), path("tz.ply"), path("scaled.json")], "scaled.json: matrix is not a rigid motion",
        "pose scaled by 1.01")
    Sh = M.copy()
    Sh[0, 1] = 0.2
    cp.write_pose(path("sheared.json"), Sh)
    bad([path("mc1.ply"), path("tz.ply"), path("sheared.json")], "sheared.json: matrix is not a rigid motion",
        "sheared pose")
    Rf = M.copy()
    Rf[0, 0] = -1
    cp.write_pose(path("mirror.json"), Rf)
    bad([path("mc1.ply"), path("tz.ply"), path("mirror.json")], "mirror.json: matrix is not a rigid motion",
        "reflection")
    Pr = M.copy()
    Pr[3, 0] = 0.1
    cp.write_pose(path("projective.json"), Pr)
    bad([path("mc1.ply"), path("tz.ply"), path("projective.json")], "projective.json: matrix is not a rigid motion",
        "last row not 0 0 0 1")
    with open(path("nomatrix.json"), "w") as fp:
        json.dump({"pose": [1, 2, 3]}, fp)
    bad([path("mc1.ply"), path("tz.ply"), path("nomatrix.json")], "nomatrix.json", "pose file without matrix")
    cp.write_pose(path("far.json"), cp.rigid(np.eye(3), (0, 0, 2000)))
    bad([path("mc1.ply"), path("tz.ply"), path("far.json")], "far.json: translation", "translation over 1 m")
    st.write_ply_ascii(path("empty.ply"), np.zeros((3, 3)), np.zeros((0, 3), int))
    bad([path("empty.ply"), path("tz.ply"), path("pose.json")], "empty.ply", "mesh without faces (MC1)")
    bad([path("mc1.ply"), path("empty.ply"), path("pose.json")], "empty.ply", "mesh without faces (TZ)")
    st.write_ply(path("metres_as_um.ply"), vm * 1000.0, fm)
    bad([path("metres_as_um.ply"), path("tz.ply"), path("pose.json")], "metres_as_um.ply: bounding box",
        "surface 10 m across (units)")
    vn = vm.copy()
    vn[7, 2] = np.nan
    st.write_ply_ascii(path("nan.ply"), vn, fm)
    bad([path("nan.ply"), path("tz.ply"), path("pose.json")], "nan.ply", "non-finite coordinate")
    bad([path("missing.ply"), path("tz.ply"), path("pose.json")], "missing.ply", "missing file")

    # good input: flat patches, every output; SPEC 6.1's rule (--rim-fade 0) for the analytic values
    rep = path("report.json")
    p = run("--law", "linear", "--rim-fade", 0, "--report", rep, path("mc1.ply"), path("tz.ply"), path("pose.json"))
    check(p.returncode == 0 and p.stderr == "", "flat patches: exit 0, nothing on stderr (%r)" % p.stderr[:200])
    out = json.loads(p.stdout) if p.returncode == 0 else {}
    keys = ["active_elements", "tangent_continued_elements", "contact_area_mm2", "max_penetration_mm",
            "mean_penetration_mm", "normal_force_N", "force_N", "moment_Nmm", "force_mc1_frame_N",
            "moment_mc1_frame_Nmm", "centre_of_pressure_mm", "passes"]
    check(all(k in out for k in keys) and set(out.get("passes", {})) == {"mc1_master", "tz_master"},
          "every output of SPEC 6.1 in the JSON, both passes")
    if out:
        want = c * 100 * d
        check(abs(out["force_N"][2] - want) < 1e-9 * want, "linear: F_z %.9f N = c A delta %.9f N" %
              (out["force_N"][2], want))
        check(abs(out["contact_area_mm2"] - 100) < 1e-9 and abs(out["mean_penetration_mm"] - d) < 1e-12 and
              abs(out["max_penetration_mm"] - d) < 1e-12, "area 100 mm^2, mean and max penetration %.2f mm" % d)
        check(out["active_elements"] == len(fm) + len(ft), "active elements: all %d of both passes" %
              (len(fm) + len(ft)))
        check(np.allclose(out["centre_of_pressure_mm"], [0, 0, -d / 2], atol=1e-9),
              "centre of pressure at the patch centre, midway (lambda 0.5): %s" % out["centre_of_pressure_mm"])
    with open(rep) as fp:
        r = json.load(fp)
    check(r.get("stage") == "saddle-contact" and r["parameters"].get("law") == "linear" and
          r["summary"].get("force_N") == out.get("force_N") and "pose" in r["inputs"],
          "report: stage, parameters, inputs and the result")
    p2 = run("--law", "linear", "--rim-fade", 0, path("mc1.ply"), path("tz.ply"), path("pose.json"))
    check(p2.stdout == p.stdout, "deterministic output")
    p = run("--rim-fade", 0, path("mc1.ply"), path("tz.ply"), path("pose.json"))
    out = json.loads(p.stdout)
    want = -2 * h * c * 100 * math.log(1 - d / (2 * h))
    check(abs(out["force_N"][2] - want) < 1e-9 * want, "nonlinear default: F_z %.9f N = -2hcA ln(1 - d/2h) %.9f N" %
          (out["force_N"][2], want))
    # the constants' rim fade w: the patches' rims (both at the same place) carry less; at least the
    # part farther than 2w from them (a mesh's band of w plus one cell) carries all
    rep2 = path("report-fade.json")
    out = json.loads(run("--report", rep2, path("mc1.ply"), path("tz.ply"), path("pose.json")).stdout)
    with open(rep2) as fp:
        w = json.load(fp)["parameters"].get("rim_fade_mm", 0)
    inner = -2 * h * c * (10 - 4 * w) ** 2 * math.log(1 - d / (2 * h))
    check(w > 0 and inner < out["force_N"][2] < want, "rim fade %.2f mm (constants): F_z %.4f N between %.4f N "
          "(all of the inner %.2f mm square) and %.4f N" % (w, out["force_N"][2], inner, 10 - 4 * w, want))
    # tangent continuation, counted
    cp.write_pose(path("deep.json"), cp.rigid(np.eye(3), (0, 0, -1.95)))
    out = json.loads(run("--rim-fade", 0, path("mc1.ply"), path("tz.ply"), path("deep.json")).stdout)
    check(out["tangent_continued_elements"] == len(fm) + len(ft), "delta 1.95 mm: every element on the tangent "
          "(%d)" % out["tangent_continued_elements"])
    # moment about the MC1 origin: MC1 frame shifted, patch off-centre
    cp.write_pose(path("off.json"), cp.rigid(np.eye(3), (2.0, 0, -d)))
    out = json.loads(run("--law", "linear", "--rim-fade", 0, "--mode", "mc1-master", path("mc1.ply"), path("tz.ply"),
                         path("off.json")).stdout)
    check(out["contact_area_mm2"] < 100 and abs(out["moment_Nmm"][0]) < 1e-9 and
          out["force_N"][2] > 0, "shifted patch: partial overlap %.3f mm^2, moment about MC1's origin %s" %
          (out["contact_area_mm2"], out["moment_Nmm"]))
    # velocities: friction against sliding
    out = json.loads(run("--law", "linear", "--mode", "mc1-master", "--friction", "0.03", "--velocity", "4,3,0",
                         path("mc1.ply"), path("tz.ply"), path("pose.json")).stdout)
    ft_ = np.array(out["force_N"][:2])
    check(np.allclose(ft_, -0.03 * out["normal_force_N"] * np.array([0.8, 0.6]), rtol=1e-9),
          "--friction 0.03 --velocity 4,3,0: F_t = -mu F_n v/|v| %s" % ft_)
    # timing mode
    p = run("--repeat", 50, path("mc1.ply"), path("tz.ply"), path("pose.json"))
    t = json.loads(p.stdout).get("timing", {})
    check(p.returncode == 0 and all(k in t for k in ("cold", "warm", "walk")) and t["cold"]["median_us"] > 0,
          "--repeat 50: timing cold %.1f us, warm %.1f us, walk %.1f us" %
          (t["cold"]["median_us"], t["warm"]["median_us"], t["walk"]["median_us"]))
    leftovers = [n for n in os.listdir(TMP) if n.startswith(".tmp-")]
    check(not leftovers, "no temporary files left")
    return summary("test_contact_stage")


if __name__ == "__main__":
    sys.exit(main())
