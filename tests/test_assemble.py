"""saddle-assemble (SPEC §5, issue 6): the model file of sim/model.h and
the surfaces it names, checked against the phantom's truth.

- A phantom (saddle-phantom seed 1) run through the pipeline's own rules
  (pipeline/Makefile; pose estimation with fewer runs) up to frames, poses
  and cartilage patches, then assembled.
- Format: every key of model.h with its type; the surfaces it names exist;
  the ligament and muscle tables and the constants (contact stiffness by
  eq. 3.46, integrator) embedded as in data/. The stage's own read-back by
  model_load is reported ("round_trip").
- Composition, recomputed here: the surfaces equal F_B^-1 P_B x_detail
  (cartilage) and F_B^-1 x_ref (bones), the reference pose F_TZ^-1 F_MC1.
- Truth: the TZ cartilage in the TZ frame lies on the analytic saddle
  y = sqrt(rho^2 - x^2) + z^2/(2 kappa) offset outward by the cartilage
  thickness (1.2 mm); the MC1 cartilage, carried by the reference pose into
  MC1's true body coordinates, on the reciprocal saddle offset by -1.2 mm;
  the reference pose near truth's F_TZ^-1 F_MC1 (the frames' own errors:
  the pipeline's TZ frame is about 1 degree off); with truth's frames and
  poses as inputs, the same surface checks within 0.15 mm.
- Mass 26.99 g, inertia 2.11 / 6.68 kg mm^2 (eq. 3.66 corrected), computed
  here from constants.json; --gravity.
- The contact at the reference pose (report): patches overlap by about
  0.2 mm (mean) and less than 2h; warnings when they do not overlap or
  overlap by more than 2h.
- Rigid invariance: all inputs moved by one motion of the reference image
  and another of the detail image give the same model surfaces to 1e-9.
- --snap: every attachment on its bone's surface, moved by the exact
  nearest-point distance (brute force here).
- --mc1-attachment-shift: a given shift moves every distal point (ligaments
  and muscles) along y_MC1; "auto" equals scipy's least-squares fit of the
  ligament lengths at the reference pose to Table B.1 (data/literature.json);
  without those lengths it is an error naming the file.
- --tz-attachment-shift: a given shift moves every proximal point
  (ligaments and muscles) along y_TZ; "apex" by r of the frames file minus
  the thesis's joint level (literature tz_joint_level_mm = 23.32), before
  the MC1 fit (which then matches scipy's fit on the moved points); without
  the level or r it is an error naming the file.
- Determinism; bad inputs (a non-rigid frame or pose, a mesh without faces
  or 1 m across, a missing key) exit 3 with one line naming the file and
  leave no model.json; usage errors exit 2.
"""
import json
import os
import shutil
import subprocess
import sys

import numpy as np

import surface_tools as st
from checks import check, summary

SRC = os.environ.get("SADDLE_SOURCE", ".")
TMP = os.path.join(os.environ.get("SADDLE_TMP", "/tmp"), "test_assemble")
DATA = os.path.join(SRC, "data")


def load(path):
    with open(path) as fp:
        return json.load(fp)


def dump(obj, path):
    with open(path, "w") as fp:
        json.dump(obj, fp)


def angdist(r1, r2):
    c = (np.trace(np.asarray(r1).T @ np.asarray(r2)) - 1) / 2
    return float(np.degrees(np.arccos(np.clip(c, -1, 1))))


def apply(M, v):
    M = np.asarray(M)
    return v @ M[:3, :3].T + M[:3, 3]


def rotation(axis, deg):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    t = np.radians(deg)
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


def motion(axis, deg, t):
    M = np.eye(4)
    M[:3, :3] = rotation(axis, deg)
    M[:3, 3] = t
    return M


# ----------------------------------------------------------------- inputs

def make_subject():
    subjects, out = os.path.join(TMP, "subjects"), os.path.join(TMP, "out")
    sub = os.path.join(subjects, "ph")
    if not os.path.exists(os.path.join(sub, "truth.json")):
        r = st.run("phantom", "--seed", 1, sub)
        if r.returncode:
            raise SystemExit("saddle-phantom failed: " + r.stderr)
        dump({"pose": {"runs": 4, "samples": 20000}}, os.path.join(sub, "subject.json"))
    o = os.path.join(out, "ph")
    targets = [os.path.join(o, "frames.json"), os.path.join(o, "poses", "tz.json"),
               os.path.join(o, "surfaces", "detail", "tz-cartilage.ply"),
               os.path.join(o, "surfaces", "detail", "mc1-cartilage.ply")]
    r = subprocess.run(["make", "--no-print-directory", "-j2", "-f", "pipeline/Makefile", "BIN=" + st.BIN,
                        "SUBJECTS=" + subjects, "OUT=" + out] + targets, cwd=SRC, capture_output=True, text=True)
    if r.returncode:
        print(r.stdout[-3000:], r.stderr[-3000:])
        raise SystemExit("make failed")
    return {"frames": targets[0], "pose-tz": targets[1], "pose-mc1": os.path.join(o, "poses", "mc1.json"),
            "tz-cartilage": targets[2], "mc1-cartilage": targets[3],
            "bones": os.path.join(o, "surfaces", "reference")}, load(os.path.join(sub, "truth.json"))


def assemble(inputs, out_dir, *extra, expect=0):
    """Run the stage; returns (CompletedProcess, model path, report path)."""
    os.makedirs(out_dir, exist_ok=True)
    model, report = os.path.join(out_dir, "model.json"), os.path.join(out_dir, "report.json")
    args = []
    for k in ("frames", "pose-tz", "pose-mc1", "tz-cartilage", "mc1-cartilage", "bones"):
        args += ["--" + k, inputs[k]]
    r = st.run("assemble", *args, "--report", report, *extra, model)
    if expect is not None and r.returncode != expect:
        print(r.stdout, r.stderr)
        raise SystemExit("saddle-assemble exited %d, expected %d" % (r.returncode, expect))
    return r, model, report


def surfaces(model_path):
    """The surfaces a model names, as (v, f) by name."""
    m = load(model_path)
    d = os.path.dirname(model_path)
    names = {b: m["bodies"][b]["display"] for b in ("tz", "mc1", "mc2", "mc3")}
    names["tz-cartilage"] = m["contact"]["tz_surface"]
    names["mc1-cartilage"] = m["contact"]["mc1_surface"]
    return {k: st.read_ply(os.path.join(d, n)) for k, n in names.items()}


# ----------------------------------------------------------------- checks

def is_rigid(M, tol=1e-9):
    M = np.asarray(M, float)
    R = M[:3, :3]
    return (M.shape == (4, 4) and np.abs(R.T @ R - np.eye(3)).max() < tol and abs(np.linalg.det(R) - 1) < tol
            and np.abs(M[3] - [0, 0, 0, 1]).max() == 0)


def read_csv(path):
    rows = [ln.strip() for ln in open(path) if ln.strip() and not ln.startswith("#")]
    head = rows[0].split(",")
    return [dict(zip(head, r.split(","))) for r in rows[1:]]


def constants():
    c = load(os.path.join(DATA, "constants.json"))
    return {s: {k: v["value"] for k, v in c[s].items() if isinstance(v, dict)} for s in c if isinstance(c[s], dict)}


def check_format(model_path, report_path):
    m = load(model_path)
    c = constants()
    check(m["stage"] == "saddle-assemble" and isinstance(m["version"], str) and m["subject"] == "ph"
          and m["units"] == "mm, N, s, t", "model: stage, version, subject (from the frames' folder), units")
    ok = all(is_rigid(m["bodies"][b]["frame"]) and os.path.isfile(os.path.join(os.path.dirname(model_path),
                                                                               m["bodies"][b]["display"]))
             for b in ("tz", "mc1", "mc2", "mc3"))
    check(ok and is_rigid(m["reference_pose"]), "model: four bodies with rigid frames and display surfaces; "
          "rigid reference_pose")
    ct = m["contact"]
    E, nu, h = c["contact"]["youngs_modulus"], c["contact"]["poisson_ratio"], c["contact"]["layer_thickness"]
    stiff = E * (1 - nu) / ((1 + nu) * (1 - 2 * nu) * 2 * h)
    check(ct["law"] == "nonlinear" and ct["mode"] == "two-pass" and ct["layer_thickness_mm"] == h
          and abs(ct["stiffness_N_mm3"] - stiff) < 1e-12 and abs(stiff - 0.99615) < 1e-4
          and ct["lambda"] == c["contact"]["contact_point_lambda"]
          and ct["tangent_fraction"] == c["contact"]["tangent_continuation"]
          and ct["damping_N_s_mm3"] == c["contact"]["damping"] and ct["friction"] == 0
          and ct["vbar_mm_s"] == c["contact"]["friction_regularisation_velocity"]
          and ct["search_distance_mm"] == 4 * h and ct["cartilage_thickness_mm"] == 1.2
          and ct["partial_elements"] is (c["contact"]["partial_elements"] == 1),
          "model: contact section (c = %.5f N/mm^3 by eq. 3.46, search 4h, partial elements as the constants)" %
          ct["stiffness_N_mm3"])
    lig = m["ligaments"]
    rows = read_csv(os.path.join(DATA, "ligaments.csv"))
    ok = lig["stiffness_N_mm2"] == c["ligament"]["stiffness"] and lig["mean_csa_mm2"] == c["ligament"]["mean_csa"]
    ok = ok and len(lig["strings"]) == len(rows) == 9
    for s, r in zip(lig["strings"], rows):
        ok = ok and s["name"] == r["name"] and s["group"] == r["group"] and s["strings"] == int(r["strings"])
        ok = ok and s["prox"] == [float(r["prox_%s_mm" % a]) for a in "xyz"]
        ok = ok and s["dist"] == [float(r["dist_%s_mm" % a]) for a in "xyz"] and s["csa_mm2"] == float(r["csa_mm2"])
    check(ok, "model: the nine ligament strings of data/ligaments.csv with K and CSA_avg")
    mus = m["muscles"]
    rows = read_csv(os.path.join(DATA, "muscles.csv"))
    cm = c["muscle"]
    ok = (mus["specific_tension_N_mm2"] == cm["specific_tension"]
          and mus["passive_at_zero_strain"] == cm["passive_at_zero_strain"]
          and mus["passive_at_strain_0_3"] == cm["passive_at_strain_0_3"]
          and mus["force_length_centre"] == cm["force_length_centre"]
          and mus["force_length_width"] == cm["force_length_width"]
          and mus["max_strain_rate_1_s"] == cm["max_strain_rate"] and mus["force_velocity"] is False)
    ok = ok and len(mus["strings"]) == len(rows) == 11
    for s, r in zip(mus["strings"], rows):
        ok = ok and s["name"] == r["name"] and s["muscle"] == r["muscle"] and s["pair"] == r["pair"]
        ok = ok and s["prox"] == [float(r["prox_%s_mm" % a]) for a in "xyz"]
        ok = ok and s["dist"] == [float(r["dist_%s_mm" % a]) for a in "xyz"]
        ok = ok and s["pcsa_mm2"] == float(r["pcsa_mm2"]) and s["l0_mm"] == float(r["l0_mm"])
        ok = ok and s["ia"] == float(r["i_a"])
    check(ok, "model: the eleven muscle strings of data/muscles.csv with the muscle constants")
    ig = m["integrator"]
    ci = c["integrator"]
    check(ig == {"rtol": ci["rtol"], "atol_mm": ci["atol_length"], "atol_rad": ci["atol_angle"],
                 "initial_step_s": ci["initial_step"], "max_step_s": ci["max_step"],
                 "output_step_s": ci["output_step"]} and ig["atol_mm"] == 0.05 and ig["atol_rad"] == 5e-5,
          "model: integrator constants (rtol 5e-5, atol 0.05 mm and 5e-5 rad, steps 1e-13 / 1e-4 / 1e-3 s)")
    check(m["gravity_mm_s2"] == [0, 0, 0], "model: gravity off by default")
    # eq. 3.66 corrected, here from the constants
    b = c["body"]
    r, hh = b["mc1_cylinder_diameter"] / 2, b["mc1_cylinder_height"]
    mass = b["mc1_density"] * 1e-12 * np.pi * r * r * hh
    mc1 = m["bodies"]["mc1"]
    Ixx, Iyy, Izz = mc1["inertia_t_mm2"]
    check(abs(mc1["mass_t"] - mass) < 1e-15 and abs(mc1["mass_t"] * 1e6 - 26.99) < 0.01,
          "MC1 mass %.4f g (26.99 g)" % (mc1["mass_t"] * 1e6))
    check(abs(Iyy - mass * r * r / 2) < 1e-15 and abs(Ixx - mass * (3 * r * r + hh * hh) / 12) < 1e-15 and Ixx == Izz
          and abs(Iyy * 1e3 - 2.11) < 0.005 and abs(Ixx * 1e3 - 6.68) < 0.005,
          "MC1 inertia Ixx = Izz = %.4f, Iyy = %.4f kg mm^2 (6.68, 2.11 about the long axis y)"
          % (Ixx * 1e3, Iyy * 1e3))
    rep = load(report_path)
    check(rep["stage"] == "saddle-assemble" and rep["summary"]["round_trip"]["loaded"]
          and rep["summary"]["round_trip"]["max_relative_difference"] == 0,
          "report: the model reads back through model_load exactly, same contact at the reference pose")
    return m, rep


def check_composition(inputs, model_path):
    """Surfaces and reference pose recomputed from the inputs."""
    m = load(model_path)
    fr = load(inputs["frames"])
    F = {b: np.asarray(fr[b.upper()]["matrix"]) for b in ("tz", "mc1", "mc2", "mc3")}
    P = {b: np.asarray(load(inputs["pose-" + b])["matrix"]) for b in ("tz", "mc1")}
    s = surfaces(model_path)
    err = 0.0
    for b in ("tz", "mc1", "mc2", "mc3"):
        err = max(err, np.abs(np.asarray(m["bodies"][b]["frame"]) - F[b]).max())
        v, f = st.read_ply(os.path.join(inputs["bones"], b + ".ply"))
        mv, mf = s[b]
        err = max(err, np.abs(mv - apply(np.linalg.inv(F[b]), v)).max())
        check((mf == f).all(), "%s display surface keeps the faces of the reference bone" % b)
    for b in ("tz", "mc1"):
        v, f = st.read_ply(inputs[b + "-cartilage"])
        mv, mf = s[b + "-cartilage"]
        err = max(err, np.abs(mv - apply(np.linalg.inv(F[b]) @ P[b], v)).max())
        check((mf == f).all(), "%s cartilage keeps the patch's faces" % b)
    err = max(err, np.abs(np.asarray(m["reference_pose"]) - np.linalg.inv(F["tz"]) @ F["mc1"]).max())
    check(err < 1e-9, "bones = F^-1 x_ref, cartilage = F^-1 P x_detail, reference pose = F_TZ^-1 F_MC1 "
          "(largest difference %.2g mm)" % err)


def saddle_offset(p, r, k):
    """Normal distance (first order) of points above y = sqrt(r^2 - x^2) + z^2/(2k)."""
    x, y, z = p.T
    fx, fz = -x / np.sqrt(r * r - x * x), z / k
    return (y - np.sqrt(r * r - x * x) - z * z / (2 * k)) / np.sqrt(1 + fx * fx + fz * fz)


def check_truth(name, model_path, truth, tol):
    m = load(model_path)
    s = surfaces(model_path)
    th = 1.2
    # TZ patch in the model's TZ frame, on its articular part
    v = s["tz-cartilage"][0]
    sel = (np.abs(v[:, 0]) < 6) & (np.abs(v[:, 2]) < 6)
    d = saddle_offset(v[sel], truth["rho"], truth["kappa"]) if sel.any() else np.array([np.inf])
    check(sel.sum() > 300 and abs(np.median(d) - th) < 0.1 and np.abs(d - th).max() < tol,
          "%s: TZ cartilage (%d vertices, |x|, |z| < 6 mm) %.3f .. %.3f (median %.3f) mm outside the analytic "
          "saddle, the cartilage thickness %.1f +- %.2f" % (name, sel.sum(), d.min(), d.max(), np.median(d), th, tol))
    # MC1 patch: through the model's reference pose into the TZ frame, then
    # into MC1's true body coordinates (the reference posture's inverse)
    post = np.asarray(truth["mc1_reference_posture"])
    q = apply(np.linalg.inv(post) @ np.asarray(m["reference_pose"]), s["mc1-cartilage"][0])
    sel = (np.abs(q[:, 0]) < 4.5) & (np.abs(q[:, 2]) < 5.5)
    d = saddle_offset(q[sel], truth["mc1_base_radius"], truth["mc1_base_kappa"]) if sel.any() else np.array([np.inf])
    inside = np.mean(np.abs(d + th) < tol)
    check(sel.sum() > 200 and abs(np.median(d) + th) < 0.1 and inside >= 0.95,
          "%s: MC1 cartilage carried by the reference pose (%d vertices): median %.3f mm, %.1f %% within "
          "-%.1f +- %.2f of MC1's base saddle (5..95 %%: %.3f .. %.3f)" % (
              name, sel.sum(), np.median(d), 100 * inside, th, tol, *np.percentile(d, [5, 95])))
    true_ref = np.linalg.inv(truth["tz_frame"]) @ np.asarray(truth["mc1_frame"])
    ref = np.asarray(m["reference_pose"])
    return angdist(ref[:3, :3], true_ref[:3, :3]), float(np.linalg.norm(ref[:3, 3] - true_ref[:3, 3]))


GAP_WORDS = "ligament attachments lie more than"


def contact_warnings(rep):
    """The report's warnings other than the attachment gaps' (check_gaps)."""
    return [w for w in rep["warnings"] if GAP_WORDS not in w]


def check_contact(rep, name):
    c = rep["summary"]["reference_contact"]
    check(c["active_elements"] > 100 and 0.1 < c["mean_penetration_mm"] < 0.3 and c["max_penetration_mm"] < 2
          and contact_warnings(rep) == [] and c["force_N"][1] > 0,
          "%s: reference contact %d elements, %.1f mm^2, mean %.3f / max %.3f mm overlap (phantom ~0.2), force "
          "%.2f N pushing MC1 distally, no warning" % (
              name, c["active_elements"], c["contact_area_mm2"], c["mean_penetration_mm"], c["max_penetration_mm"],
              c["force_magnitude_N"], ))


def truth_inputs(inputs, truth, d):
    """The same surfaces with truth's frames and poses."""
    os.makedirs(d, exist_ok=True)
    fr = {b.upper(): {"matrix": truth[b + "_frame"]} for b in ("tz", "mc1", "mc2", "mc3")}
    out = dict(inputs)
    out["frames"] = os.path.join(d, "frames.json")
    dump(fr, out["frames"])
    for b in ("tz", "mc1"):
        out["pose-" + b] = os.path.join(d, b + "-pose.json")
        dump({"matrix": truth["pose_" + b]}, out["pose-" + b])
    return out


def moved_inputs(inputs, d, G, D):
    """Every input in a reference image moved by G and a detail image moved by D."""
    os.makedirs(os.path.join(d, "bones"), exist_ok=True)
    out = {"bones": os.path.join(d, "bones")}
    fr = load(inputs["frames"])
    for b in ("TZ", "MC1", "MC2", "MC3"):
        fr[b]["matrix"] = (G @ np.asarray(fr[b]["matrix"])).tolist()
    out["frames"] = os.path.join(d, "frames.json")
    dump(fr, out["frames"])
    for b in ("tz", "mc1"):
        out["pose-" + b] = os.path.join(d, b + "-pose.json")
        dump({"matrix": (G @ np.asarray(load(inputs["pose-" + b])["matrix"]) @ np.linalg.inv(D)).tolist()},
             out["pose-" + b])
        v, f = st.read_ply(inputs[b + "-cartilage"])
        out[b + "-cartilage"] = os.path.join(d, b + "-cartilage.ply")
        st.write_ply(out[b + "-cartilage"], apply(D, v), f)
    for b in ("tz", "mc1", "mc2", "mc3"):
        v, f = st.read_ply(os.path.join(inputs["bones"], b + ".ply"))
        st.write_ply(os.path.join(out["bones"], b + ".ply"), apply(G, v), f)
    return out


def closest_on_mesh(p, v, f):
    """Exact distance from p to a triangle mesh and the nearest point (brute force)."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    n = np.cross(b - a, c - a)
    nn = np.einsum("ij,ij->i", n, n)
    ok = nn > 0
    t = np.where(ok, np.einsum("ij,ij->i", p - a, n) / np.where(ok, nn, 1), 0)
    q = p - t[:, None] * n                   # projection on the plane
    def inside(u, w):
        return np.einsum("ij,ij->i", np.cross(w - u, q - u), n) >= 0
    ins = ok & inside(a, b) & inside(b, c) & inside(c, a)
    best = np.where(ins[:, None], q, np.inf)
    for u, w in ((a, b), (b, c), (c, a)):     # else the nearest point is on an edge
        e = w - u
        ee = np.einsum("ij,ij->i", e, e)
        s = np.clip(np.einsum("ij,ij->i", p - u, e) / np.where(ee > 0, ee, 1), 0, 1)
        cand = u + s[:, None] * e
        better = (~ins) & (np.linalg.norm(cand - p, axis=1) < np.linalg.norm(best - p, axis=1))
        best = np.where(better[:, None], cand, best)
    dist = np.linalg.norm(best - p, axis=1)
    i = int(np.argmin(dist))
    return float(dist[i]), best[i]


def nearest_on_bones(model):
    """f(prox, dist) -> (proximal bone, (distance, point)), (distance, point)
    on MC1: the closest points of the model's bones, found here (proximal:
    the nearest of TZ, MC2, MC3 in the TZ frame)."""
    m, s = load(model), surfaces(model)
    F = {b: np.asarray(m["bodies"][b]["frame"]) for b in ("tz", "mc1", "mc2", "mc3")}
    fixed = {b: (apply(np.linalg.inv(F["tz"]) @ F[b], s[b][0]), s[b][1]) for b in ("tz", "mc2", "mc3")}

    def nearest(prox, dist):
        dp = {b: closest_on_mesh(prox, *fixed[b]) for b in fixed}
        bone = min(dp, key=lambda b: dp[b][0])
        return bone, dp[bone], closest_on_mesh(dist, *s["mc1"])
    return nearest


def check_gaps(model, report, stderr):
    """Without --snap: each ligament end's distance from its bone (proximal:
    nearest of TZ, MC2, MC3 in the TZ frame; distal: MC1), against the
    closest points found here, and the warning for those beyond 5 mm."""
    m, rep = load(model), load(report)
    nearest = nearest_on_bones(model)
    gaps = rep["summary"].get("attachment_gaps") or []
    worst, far = 0.0, 0
    for g, lig in zip(gaps, m["ligaments"]["strings"]):
        prox, dist = np.asarray(lig["prox"]), np.asarray(lig["dist"])
        _, (dp, _), (dd, _) = nearest(prox, dist)
        worst = max(worst, abs(g["prox_moved_mm"] - dp), abs(g["dist_moved_mm"] - dd),
                    np.abs(np.asarray(g["prox_from"]) - prox).max())
        far += (dp > 5) + (dd > 5)
    check(len(gaps) == len(m["ligaments"]["strings"]) and worst < 1e-9 and "snap" not in rep["summary"],
          "attachment_gaps: every ligament end's distance from its bone as computed here (largest difference "
          "%.2g mm); the attachments unmoved" % worst)
    warned = [w for w in rep["warnings"] if GAP_WORDS in w]
    check((far == 0 and not warned and GAP_WORDS not in stderr) or
          (far > 0 and len(warned) == 1 and warned[0].startswith("%d ligament attachments" % far) and
           GAP_WORDS in stderr),
          "%d ligament ends more than 5 mm from their bones: %s" % (far, warned[0] if warned else "no warning"))


def check_snap(inputs):
    _, model, report = assemble(inputs, os.path.join(TMP, "snap"), "--snap", "--cartilage-thickness", "0.9")
    m, rep = load(model), load(report)
    check(m["contact"]["cartilage_thickness_mm"] == 0.9, "--cartilage-thickness 0.9 reaches the model file")
    nearest = nearest_on_bones(model)
    orig = read_csv(os.path.join(DATA, "ligaments.csv"))
    worst, moved = 0.0, []
    for row, sn, lig in zip(orig, rep["summary"]["snap"], m["ligaments"]["strings"]):
        prox = np.array([float(row["prox_%s_mm" % a]) for a in "xyz"])
        dist = np.array([float(row["dist_%s_mm" % a]) for a in "xyz"])
        bone, dp, dd = nearest(prox, dist)
        worst = max(worst, abs(sn["prox_moved_mm"] - dp[0]), abs(sn["dist_moved_mm"] - dd[0]),
                    np.abs(np.asarray(lig["prox"]) - dp[1]).max(), np.abs(np.asarray(lig["dist"]) - dd[1]).max(),
                    abs(np.linalg.norm(np.asarray(lig["prox"]) - prox) - sn["prox_moved_mm"]),
                    np.abs(np.asarray(sn["prox_from"]) - prox).max())
        worst = max(worst, 0 if sn["prox_bone"] == bone else np.inf)
        moved.append("%s %.2f/%.2f" % (lig["name"], sn["prox_moved_mm"], sn["dist_moved_mm"]))
    check(worst < 1e-9, "--snap: each attachment at the exact nearest point of its bone (proximal: nearest of TZ, "
          "MC2, MC3), distances as reported (largest difference %.2g); moved mm prox/dist: %s" % (worst,
                                                                                                ", ".join(moved)))
    check(m["muscles"]["strings"][0]["prox"] == [-7.16, 23.32, -7.40], "--snap leaves the muscles alone")
    check(not any(GAP_WORDS in w for w in rep["warnings"]) and "attachment_gaps" not in rep["summary"],
          "--snap: no attachment-gap warning (the ends are on the bones)")


def check_bad(inputs):
    d = os.path.join(TMP, "bad")
    shutil.rmtree(d, ignore_errors=True)
    os.makedirs(d)
    cases = []
    fr = load(inputs["frames"])
    bad = json.loads(json.dumps(fr))
    bad["TZ"]["matrix"] = (np.diag([1.001, 1, 1, 1]) @ np.asarray(fr["TZ"]["matrix"])).tolist()
    dump(bad, os.path.join(d, "frames-scaled.json"))
    cases.append(("a frame scaled by 1.001", "frames", os.path.join(d, "frames-scaled.json"), "rigid"))
    bad = json.loads(json.dumps(fr))
    del bad["MC3"]
    dump(bad, os.path.join(d, "frames-no-mc3.json"))
    cases.append(("frames without MC3", "frames", os.path.join(d, "frames-no-mc3.json"), "MC3"))
    P = np.asarray(load(inputs["pose-mc1"])["matrix"])
    P[:3, :3] = P[:3, :3] @ np.array([[1, 0.001, 0], [0, 1, 0], [0, 0, 1]])
    dump({"matrix": P.tolist()}, os.path.join(d, "pose-sheared.json"))
    cases.append(("a sheared pose", "pose-mc1", os.path.join(d, "pose-sheared.json"), "rigid"))
    dump({"R": np.eye(3).tolist()}, os.path.join(d, "pose-no-matrix.json"))
    cases.append(("a pose without matrix", "pose-tz", os.path.join(d, "pose-no-matrix.json"), "matrix"))
    st.write_ply(os.path.join(d, "no-faces.ply"), np.eye(3), np.zeros((0, 3), int))
    cases.append(("a cartilage mesh without faces", "tz-cartilage", os.path.join(d, "no-faces.ply"), "faces"))
    v, f = st.read_ply(inputs["mc1-cartilage"])
    st.write_ply(os.path.join(d, "metres.ply"), v * 1000, f)
    cases.append(("a cartilage mesh in micrometres", "mc1-cartilage", os.path.join(d, "metres.ply"), "1 m"))
    os.makedirs(os.path.join(d, "bones"))
    for b in ("tz", "mc1", "mc2"):
        shutil.copy(os.path.join(inputs["bones"], b + ".ply"), os.path.join(d, "bones"))
    st.write_ply(os.path.join(d, "bones", "mc3.ply"), np.eye(3), np.zeros((0, 3), int))
    cases.append(("a display bone without faces", "bones", os.path.join(d, "bones"), "faces"))
    for what, key, path, word in cases:
        ins = dict(inputs)
        ins[key] = path
        o = os.path.join(d, key + "-" + os.path.basename(path).split(".")[0])
        r, model, report = assemble(ins, o, expect=None)
        lines = r.stderr.strip().split("\n")
        named = path if key != "bones" else os.path.join(path, "mc3.ply")
        check(r.returncode == 3 and len(lines) == 1 and lines[0].startswith("saddle-assemble: " + named)
              and word in lines[0] and sorted(os.listdir(o)) == [],
              "%s: exit 3, one line naming the file, no output (%s)" % (what, lines[0]))
    for args, what in (((), "no arguments"), (("--frames", inputs["frames"], "x.json"), "missing inputs"),
                       (("--gravity", "down", "x.json"), "a bad --gravity"), (("--bogus",), "an unknown option")):
        r = st.run("assemble", *args)
        check(r.returncode == 2 and r.stderr.startswith("saddle-assemble: "), "usage error (%s): exit 2" % what)
    r = st.run("assemble", "--help")
    check(r.returncode == 0 and "--gravity G" in r.stdout and "[" in r.stdout, "--help: exit 0, defaults shown")


def table(rows, key):
    """The proximal or distal points of a CSV table, n x 3."""
    return np.array([[float(r["%s_%s_mm" % (key, a)]) for a in "xyz"] for r in rows])


def fit_mc1_shift(prox, dist, P, names):
    """scipy's least-squares shift along y_MC1 of the ligament lengths at
    the reference pose P to Table B.1: (shift, rms at it, rms at 0)."""
    from scipy.optimize import minimize_scalar
    l0 = load(os.path.join(DATA, "literature.json"))["ligament_l0_mm"]["values"]
    ref = np.array([l0[n] for n in names])

    def rms(y):
        d = dist + [0, y, 0]
        return float(np.sqrt(np.mean((np.linalg.norm(prox - apply(P, d), axis=1) - ref) ** 2)))
    grid = np.arange(-40, 40.001, 0.1)
    y0 = grid[int(np.argmin([rms(y) for y in grid]))]
    fit = minimize_scalar(rms, bracket=(y0 - 0.1, y0, y0 + 0.1), tol=1e-12)
    return fit.x, fit.fun, rms(0)


def check_shift(inputs):
    """--mc1-attachment-shift: every distal point (ligaments and muscles)
    moved along y_MC1; "auto" against an independent fit of the ligament
    lengths at the reference pose to the thesis's Table B.1."""
    _, model, report = assemble(inputs, os.path.join(TMP, "shift-given"), "--mc1-attachment-shift", "-3.25")
    m, rep = load(model), load(report)
    lig, mus = read_csv(os.path.join(DATA, "ligaments.csv")), read_csv(os.path.join(DATA, "muscles.csv"))
    want_l, want_m = table(lig, "dist"), table(mus, "dist")
    got_l = np.array([x["dist"] for x in m["ligaments"]["strings"]])
    got_m = np.array([x["dist"] for x in m["muscles"]["strings"]])
    want_l[:, 1] -= 3.25
    want_m[:, 1] -= 3.25
    worst = max(np.abs(got_l - want_l).max(), np.abs(got_m - want_m).max())
    prox_same = np.abs(np.array([x["prox"] for x in m["ligaments"]["strings"]]) - table(lig, "prox")).max()
    check(worst < 1e-12 and prox_same == 0, "--mc1-attachment-shift -3.25: every distal point (ligaments and "
          "muscles) 3.25 mm down y_MC1, proximal points unchanged (%.2g)" % worst)
    sh = rep["summary"]["mc1_attachment_shift"]
    check(sh["mode"] == "given" and sh["shift_mm"] == -3.25 and sh["ligaments_compared"] == 9
          and rep["parameters"]["mc1_attachment_shift"] == -3.25, "report: the given shift and 9 ligaments compared")

    _, model, report = assemble(inputs, os.path.join(TMP, "shift-auto"), "--mc1-attachment-shift", "auto")
    m, sh = load(model), load(report)["summary"]["mc1_attachment_shift"]
    prox, dist = table(lig, "prox"), table(lig, "dist")
    fx, ffun, f0 = fit_mc1_shift(prox, dist, np.asarray(m["reference_pose"]), [r["name"] for r in lig])
    got = np.array([x["dist"] for x in m["ligaments"]["strings"]])[:, 1] - dist[:, 1]
    check(abs(sh["shift_mm"] - fx) < 1e-5 and np.abs(got - sh["shift_mm"]).max() < 1e-12
          and abs(sh["l0_rms_vs_thesis_after_mm"] - ffun) < 1e-9 and abs(sh["l0_rms_vs_thesis_before_mm"] - f0) < 1e-9
          and sh["mode"] == "auto",
          "auto: shift %.4f mm = scipy's least-squares fit %.4f; ligament lengths vs Table B.1 %.2f -> %.2f mm rms"
          % (sh["shift_mm"], fx, sh["l0_rms_vs_thesis_before_mm"], sh["l0_rms_vs_thesis_after_mm"]))
    check(sh["l0_rms_vs_thesis_after_mm"] < 0.5 * sh["l0_rms_vs_thesis_before_mm"] and -12 < sh["shift_mm"] < -7,
          "phantom (a whole MC1): the fit moves the attachments 7-12 mm towards the joint and halves the misfit")

    d = os.path.join(TMP, "shift-bad")
    os.makedirs(d, exist_ok=True)
    dump({"about": "no lengths"}, os.path.join(d, "literature.json"))
    r, model, _ = assemble(inputs, os.path.join(d, "out"), "--mc1-attachment-shift", "auto", "--literature",
                           os.path.join(d, "literature.json"), expect=None)
    check(r.returncode == 3 and r.stderr.count("\n") == 1 and os.path.join(d, "literature.json") in r.stderr
          and "ligament_l0_mm" in r.stderr and not os.path.exists(model),
          "auto without the thesis's lengths: exit 3 naming the file, no model (%s)" % r.stderr.strip())
    for bad in ("sideways", "60", "nan"):
        r = st.run("assemble", "--mc1-attachment-shift", bad, "x.json")
        check(r.returncode == 2 and "--mc1-attachment-shift" in r.stderr, "--mc1-attachment-shift %s: exit 2" % bad)


def check_tz_shift(inputs):
    """--tz-attachment-shift: every proximal point (ligaments and muscles)
    moved along y_TZ, by a given length or by r - 23.32 mm ("apex"), before
    the MC1 fit."""
    lig, mus = read_csv(os.path.join(DATA, "ligaments.csv")), read_csv(os.path.join(DATA, "muscles.csv"))

    def moved(model, dy):
        """largest error of the proximal points against the table's moved by
        dy, and of the distal points against the table's"""
        m = load(model)
        e = 0.0
        for rows, key in ((lig, "ligaments"), (mus, "muscles")):
            got = m[key]["strings"]
            want = table(rows, "prox") + [0, dy, 0]
            e = max(e, np.abs(np.array([x["prox"] for x in got]) - want).max(),
                    np.abs(np.array([x["dist"] for x in got]) - table(rows, "dist")).max())
        return e

    _, model, report = assemble(inputs, os.path.join(TMP, "tz-given"), "--tz-attachment-shift", "2.5")
    rep = load(report)
    sh = rep["summary"]["tz_attachment_shift"]
    check(moved(model, 2.5) < 1e-12 and sh["mode"] == "given" and sh["shift_mm"] == 2.5 and sh["tz_r_mm"] is None
          and rep["parameters"]["tz_attachment_shift"] == 2.5,
          "--tz-attachment-shift 2.5: every proximal point (ligaments and muscles) 2.5 mm up y_TZ, distal "
          "points unchanged; the report says so")

    r_tz = load(inputs["frames"])["TZ"]["r"]
    level = load(os.path.join(DATA, "literature.json"))["tz_joint_level_mm"]["value"]
    _, model, report = assemble(inputs, os.path.join(TMP, "tz-apex"), "--tz-attachment-shift", "apex",
                                "--mc1-attachment-shift", "auto")
    m, rep = load(model), load(report)
    sh, msh = rep["summary"]["tz_attachment_shift"], rep["summary"]["mc1_attachment_shift"]
    dy = r_tz - 23.32
    got_prox = np.array([x["prox"] for x in m["ligaments"]["strings"]])
    check(level == 23.32 and abs(sh["shift_mm"] - dy) < 1e-12 and sh["mode"] == "apex" and sh["tz_r_mm"] == r_tz
          and sh["thesis_joint_level_mm"] == 23.32 and np.abs(got_prox - table(lig, "prox") - [0, dy, 0]).max() < 1e-12,
          "apex: every proximal point moved by r - 23.32 = %.4f mm (r = %.4f mm of the frames file)" % (dy, r_tz))
    check(-3.6 < dy < -3.0, "phantom (rho = 20 mm): apex moves the proximal points 3.0-3.6 mm proximally (%.3f)" % dy)
    fx, ffun, _ = fit_mc1_shift(table(lig, "prox") + [0, dy, 0], table(lig, "dist"), np.asarray(m["reference_pose"]),
                                [x["name"] for x in lig])
    check(abs(msh["shift_mm"] - fx) < 1e-5 and abs(msh["l0_rms_vs_thesis_after_mm"] - ffun) < 1e-9,
          "apex with the MC1 shift auto: the MC1 fit is made on the moved proximal points (%.4f = scipy %.4f mm)"
          % (msh["shift_mm"], fx))

    d = os.path.join(TMP, "tz-bad")
    os.makedirs(d, exist_ok=True)
    lit = load(os.path.join(DATA, "literature.json"))
    del lit["tz_joint_level_mm"]
    dump(lit, os.path.join(d, "literature.json"))
    r, model, _ = assemble(inputs, os.path.join(d, "out"), "--tz-attachment-shift", "apex", "--literature",
                           os.path.join(d, "literature.json"), expect=None)
    check(r.returncode == 3 and r.stderr.count("\n") == 1 and os.path.join(d, "literature.json") in r.stderr
          and "tz_joint_level_mm" in r.stderr and not os.path.exists(model),
          "apex without the thesis's joint level: exit 3 naming the file, no model (%s)" % r.stderr.strip())
    fr = load(inputs["frames"])
    del fr["TZ"]["r"]
    dump(fr, os.path.join(d, "frames.json"))
    r, model, _ = assemble(dict(inputs, frames=os.path.join(d, "frames.json")), os.path.join(d, "out2"),
                           "--tz-attachment-shift", "apex", expect=None)
    check(r.returncode == 3 and os.path.join(d, "frames.json") in r.stderr and "\"r\"" in r.stderr
          and not os.path.exists(model), "apex with a frames file without the TZ's r: exit 3 naming the file (%s)"
          % r.stderr.strip())
    fr["TZ"]["r"] = 80.0
    dump(fr, os.path.join(d, "frames-flat.json"))
    r, model, _ = assemble(dict(inputs, frames=os.path.join(d, "frames-flat.json")), os.path.join(d, "out3"),
                           "--tz-attachment-shift", "apex", expect=None)
    check(r.returncode == 3 and os.path.join(d, "frames-flat.json") in r.stderr and "56.68 mm" in r.stderr
          and not os.path.exists(model), "apex with r = 80 mm (a shift of 56.68 mm, beyond 50): exit 3 naming the "
          "file (%s)" % r.stderr.strip())
    for bad in ("sideways", "60", "nan"):
        r = st.run("assemble", "--tz-attachment-shift", bad, "x.json")
        check(r.returncode == 2 and "--tz-attachment-shift" in r.stderr, "--tz-attachment-shift %s: exit 2" % bad)


def check_warnings(inputs, truth):
    """MC1's pose moved along TZ's y (distal): the patches part or press too deep."""
    fr = load(inputs["frames"])
    y = np.asarray(fr["TZ"]["matrix"])[:3, 1]
    for shift, word in ((5.0, "do not overlap"), (-2.5, "beyond the cartilage")):
        d = os.path.join(TMP, "warn%+g" % shift)
        os.makedirs(d, exist_ok=True)
        P = np.asarray(load(inputs["pose-mc1"])["matrix"])
        P[:3, 3] += shift * y
        ins = dict(inputs)
        ins["pose-mc1"] = os.path.join(d, "pose.json")
        dump({"matrix": P.tolist()}, ins["pose-mc1"])
        r, model, report = assemble(ins, d)
        rep = load(report)
        c = rep["summary"]["reference_contact"]
        cw = contact_warnings(rep)
        check(word in r.stderr and len(cw) == 1 and word in cw[0] and os.path.isfile(model),
              "MC1 moved %+g mm distally: warning \"%s\" (max penetration %.2f mm, %d elements), model written"
              % (shift, cw[0] if cw else "", c["max_penetration_mm"], c["active_elements"]))


def main():
    if not os.path.exists(st.exe("assemble")):
        print("skip: %s is not built" % st.exe("assemble"))
        return 77
    os.makedirs(TMP, exist_ok=True)
    inputs, truth = make_subject()

    r0, model, report = assemble(inputs, os.path.join(TMP, "a", "model"))
    m, rep = check_format(model, report)
    check_gaps(model, report, r0.stderr)
    check_composition(inputs, model)
    deg, mm = check_truth("pipeline frames and poses", model, truth, 0.3)
    sh = rep["summary"]["mc1_attachment_shift"]
    check(sh["mode"] == "given" and sh["shift_mm"] == 0 and
          [x["dist"] for x in load(model)["ligaments"]["strings"]][3] == [-1.7527, -0.7728, 9.4222],
          "default: SPEC's attachments as they are (shift 0)")
    check(rep["summary"]["tz_attachment_shift"]["shift_mm"] == 0 and
          [x["prox"] for x in load(model)["ligaments"]["strings"]][3] == [-3.4871, 21.5372, 6.6001],
          "default: no TZ attachment shift either")
    check(deg < 1.5 and mm < 1.0, "reference pose %.3f deg, %.3f mm from truth's F_TZ^-1 F_MC1 (the frames' own "
          "errors; within 1.5 deg, 1 mm)" % (deg, mm))
    check_contact(rep, "pipeline")

    tin = truth_inputs(inputs, truth, os.path.join(TMP, "truth-in"))
    _, tmodel, treport = assemble(tin, os.path.join(TMP, "truth"))
    deg, mm = check_truth("truth frames and poses", tmodel, truth, 0.15)
    check(deg < 1e-9 and mm < 1e-9, "truth frames: reference pose = truth's F_TZ^-1 F_MC1 (%.2g deg, %.2g mm)"
          % (deg, mm))
    check_contact(load(treport), "truth")

    # rigid invariance: the same model from moved images
    G = motion([0.3, -1, 0.5], 47, [31.5, -20.25, 55.0])
    D = motion([-1, 0.2, 0.7], -123, [-7.0, 140.0, 12.5])
    mv = moved_inputs(inputs, os.path.join(TMP, "moved-in"), G, D)
    _, mmodel, _ = assemble(mv, os.path.join(TMP, "moved"), "--subject", "ph")
    s0, s1 = surfaces(model), surfaces(mmodel)
    err = max(np.abs(s0[k][0] - s1[k][0]).max() for k in s0)
    err = max(err, np.abs(np.asarray(load(model)["reference_pose"]) - np.asarray(load(mmodel)["reference_pose"])).max())
    faces = all((s0[k][1] == s1[k][1]).all() for k in s0)
    check(err < 1e-9 and faces, "inputs moved by one rigid motion of each image: same surfaces and reference pose "
          "(largest difference %.2g mm)" % err)

    # determinism, --subject, --gravity
    _, model2, _ = assemble(inputs, os.path.join(TMP, "b", "model"))
    same = all(open(os.path.join(os.path.dirname(model), n), "rb").read() ==
               open(os.path.join(os.path.dirname(model2), n), "rb").read()
               for n in ("model.json", "tz.ply", "mc1.ply", "mc2.ply", "mc3.ply", "tz-cartilage.ply",
                         "mc1-cartilage.ply"))
    check(same, "deterministic: a second run writes the same bytes")
    _, gmodel, _ = assemble(inputs, os.path.join(TMP, "gravity"), "--gravity", "9810", "--subject", "s-01")
    g = load(gmodel)
    check(g["gravity_mm_s2"] == [0, -9810, 0] and g["subject"] == "s-01",
          "--gravity 9810: [0, -9810, 0] mm/s^2 along -y of the TZ frame; --subject")

    check_snap(inputs)
    check_shift(inputs)
    check_tz_shift(inputs)
    check_warnings(inputs, truth)
    check_bad(inputs)

    return summary("test_assemble")


if __name__ == "__main__":
    sys.exit(main())
