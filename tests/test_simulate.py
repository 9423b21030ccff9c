"""saddle-simulate (SPEC §7.2-7.3; issue 6 acceptance 2, 3, 4, 6, 7).

The model is built by the pipeline's own stages (pipeline/Makefile up to
out/phantom/model/model.json: phantom seed 1, surfaces, frames, poses,
saddle-assemble) in SADDLE_TMP, then saddle-equilibrium. Checked against
truths computed here, independently of the C code:

- the CSV: the columns of the shared format in model order, the output
  grid, Euler angles recomputed from the quaternion columns (R(0) R(t)^T =
  Rx Ry Rz), the muscles' alpha against the experiment's piecewise-linear
  profile, every ligament's r from the attachments and the pose and its
  force by eq. 3.64, the net force and moment as the sum of the contact
  and every string's force along its line (moments about the MC1 origin);
- the report: its fields against the CSV's last row; byte-identical CSVs
  from two runs; the analytic and IDA's difference-quotient Jacobians agree;
- energy (acceptance 3): contact, damping and friction off, no activation,
  rtol = atol (both, mm and rad) = 1e-8, from a perturbed pose with velocity: kinetic +
  ligament elastic ((CSA_i/CSA_avg) K (r - l0)^3 / 3) + passive muscle
  elastic (l0 / c1 exp(c1 eps + c2), once per pair) conserved to 1e-4 of
  the total and of the largest kinetic energy;
- drift (acceptance 2): from the equilibrium with no activation, 0.5 s,
  with the contact: < 0.01 deg and < 0.005 mm;
- |q| stays 1 to 1e-9 (the report's quaternion_norm_drift);
- a non-physiological run (MC1 started 2.5 mm into TZ: penetration > 2h)
  and an integrator failure (a 1e-9 s step limit: too much work) exit 1,
  keep OUT.partial.csv, never OUT.csv (a stale one is removed), report the
  time; a later complete run removes the stale partial file;
- --help, usage errors (2) and invalid inputs (3: unknown muscle, bad knots,
  unknown override, a broken model) with messages naming the file, and no
  output;
- SPEC §6.4's attachments as printed (subject.json: both shifts 0) on the
  phantom's whole MC1: flexion tips MC1 out
  of the joint (caught, t ~ 0.15 s); with saddle-assemble
  --mc1-attachment-shift auto it runs on; with the sample subject's settings
  (--tz-attachment-shift apex as well) the whole flexion comes to rest at
  20-35 deg (thesis 26.36) with no fast turn, where the MC1 shift alone
  swings MC1 through the joint.
"""
import csv
import json
import math
import os
import subprocess
import sys

import numpy as np

import surface_tools as st
from checks import check, summary

SRC = os.environ.get("SADDLE_SOURCE", os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
TMP = os.path.join(os.environ.get("SADDLE_TMP", "/tmp"), "test_simulate")
EXPERIMENTS = os.path.join(SRC, "data", "experiments")


def path(name):
    return os.path.join(TMP, name)


def load(p):
    with open(p) as fp:
        return json.load(fp)


def simulate(*args):
    return st.run("simulate", "--no-progress", *args)


def build_model():
    """out/phantom/model/model.json by the pipeline, equilibrium.json by
    saddle-equilibrium (None if that stage is not built yet)."""
    subjects, out = path("subjects"), path("out")
    if not os.path.exists(os.path.join(subjects, "phantom", "reference.nii.gz")):
        p = st.run("phantom", "--seed", 1, os.path.join(subjects, "phantom"))
        if p.returncode:
            raise SystemExit("saddle-phantom failed: " + p.stderr)
    # SPEC §6.4's attachments as printed (the pipeline's default shifts carry them to the
    # bones; check_sample_settings runs those)
    with open(os.path.join(subjects, "phantom", "subject.json"), "w") as fp:
        json.dump({"model": {"tz_attachment_shift": 0, "mc1_attachment_shift": 0}}, fp)
    model = os.path.join(out, "phantom", "model", "model.json")
    r = subprocess.run(["make", "--no-print-directory", "-j2", "-f", "pipeline/Makefile", "BIN=" + st.BIN,
                        "SUBJECTS=" + subjects, "OUT=" + out, model], cwd=SRC, capture_output=True, text=True)
    if r.returncode:
        print(r.stdout[-3000:], r.stderr[-3000:])
        raise SystemExit("make failed")
    eq = os.path.join(out, "phantom", "equilibrium.json")
    if not os.access(st.exe("equilibrium"), os.X_OK):
        return model, None
    if not os.path.exists(eq) or os.path.getmtime(eq) < os.path.getmtime(model):
        p = st.run("equilibrium", model, eq)
        if p.returncode:
            raise SystemExit("saddle-equilibrium failed: " + p.stderr)
    return model, eq


def read_csv(p):
    with open(p) as fp:
        rows = list(csv.reader(fp))
    return rows[0], np.array(rows[1:], float)


def expected_header(model):
    h = ("t_s,x_mm,y_mm,z_mm,qw,qx,qy,qz,adduction_deg,pronation_deg,flexion_deg,vx_mm_s,vy_mm_s,vz_mm_s,"
         "wx_rad_s,wy_rad_s,wz_rad_s,contact_active,contact_tangent,contact_area_mm2,contact_max_pen_mm,"
         "contact_mean_pen_mm,contact_normal_N,contact_fx_N,contact_fy_N,contact_fz_N,contact_mx_Nmm,contact_my_Nmm,"
         "contact_mz_Nmm,contact_cop_x_mm,contact_cop_y_mm,contact_cop_z_mm").split(",")
    for s in model["ligaments"]["strings"]:
        h += [s["name"] + k for k in ("_r_mm", "_deflection_mm", "_force_N")]
    for s in model["muscles"]["strings"]:
        h += [s["name"] + k for k in ("_alpha", "_r_mm", "_strain", "_fl", "_active_N", "_passive_N", "_force_N")]
    return h + ["net_fx_N", "net_fy_N", "net_fz_N", "net_mx_Nmm", "net_my_Nmm", "net_mz_Nmm"]


def quat_matrix(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def euler_xyz(R):
    """R = Rx(a) Ry(b) Rz(g): R[0,2] = sin b, R[0,0] = cos b cos g, R[1,2] = -sin a cos b."""
    b = math.asin(max(-1.0, min(1.0, R[0, 2])))
    return math.atan2(-R[1, 2], R[2, 2]), b, math.atan2(-R[0, 1], R[0, 0])


def angdist_deg(R1, R2):
    c = (np.trace(R1.T @ R2) - 1) / 2
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def alpha_profile(knots, t):
    k = np.asarray(knots, float)
    return float(np.interp(t, k[:, 0], k[:, 1]))


class Table:
    def __init__(self, p):
        self.header, self.a = read_csv(p)
        self.c = {n: i for i, n in enumerate(self.header)}

    def col(self, n):
        return self.a[:, self.c[n]]

    def vec(self, *names):
        return np.stack([self.col(n) for n in names], axis=1)

    def pose(self, i):
        q = self.a[i, [self.c[n] for n in ("qw", "qx", "qy", "qz")]]
        return quat_matrix(q), self.a[i, [self.c[n] for n in ("x_mm", "y_mm", "z_mm")]]


def check_rows(model, exp, T, what):
    """Every row against the geometry, eq. 3.64 and the activation profile."""
    n = len(T.a)
    R0, _ = T.pose(0)
    worst = {"euler": 0, "alpha": 0, "lig_r": 0, "lig_f": 0, "net_f": 0, "net_m": 0, "qnorm": 0}
    L = model["ligaments"]
    for i in range(n):
        R, p = T.pose(i)
        a, b, g = euler_xyz(R0 @ R.T)
        worst["euler"] = max(worst["euler"], np.abs(np.degrees([a, b, g]) -
                                                     T.a[i, [T.c["adduction_deg"], T.c["pronation_deg"],
                                                             T.c["flexion_deg"]]]).max())
        q = T.a[i, [T.c[k] for k in ("qw", "qx", "qy", "qz")]]
        worst["qnorm"] = max(worst["qnorm"], abs(np.linalg.norm(q) - 1))
        t = T.a[i, 0]
        F = T.a[i, [T.c[k] for k in ("contact_fx_N", "contact_fy_N", "contact_fz_N")]].copy()
        M = T.a[i, [T.c[k] for k in ("contact_mx_Nmm", "contact_my_Nmm", "contact_mz_Nmm")]].copy()
        for s in L["strings"] + model["muscles"]["strings"]:
            d = R @ np.asarray(s["dist"])
            line = np.asarray(s["prox"]) - (d + p)
            r = np.linalg.norm(line)
            f = T.a[i, T.c[s["name"] + "_force_N"]]
            F += f * line / r
            M += np.cross(d, f * line / r)
            if "csa_mm2" in s:
                worst["lig_r"] = max(worst["lig_r"], abs(r - T.a[i, T.c[s["name"] + "_r_mm"]]))
                x = T.a[i, T.c[s["name"] + "_deflection_mm"]]
                want = s["csa_mm2"] / s["strings"] / L["mean_csa_mm2"] * L["stiffness_N_mm2"] * max(x, 0) ** 2
                worst["lig_f"] = max(worst["lig_f"], abs(f - want) / max(1, want))
            else:
                want = alpha_profile(exp["activations"][s["muscle"]], t) if s["muscle"] in exp["activations"] else 0
                worst["alpha"] = max(worst["alpha"], abs(T.a[i, T.c[s["name"] + "_alpha"]] - want))
        net_f = T.a[i, [T.c[k] for k in ("net_fx_N", "net_fy_N", "net_fz_N")]]
        net_m = T.a[i, [T.c[k] for k in ("net_mx_Nmm", "net_my_Nmm", "net_mz_Nmm")]]
        scale = 1 + np.abs(F).max()
        worst["net_f"] = max(worst["net_f"], np.abs(net_f - F).max() / scale)
        worst["net_m"] = max(worst["net_m"], np.abs(net_m - R.T @ M).max() / (1 + np.abs(M).max()))
    print("%s: worst over %d rows: %s" % (what, n, ", ".join("%s %.2g" % kv for kv in worst.items())))
    check(worst["euler"] < 1e-5, what + ": Euler angles = Rx Ry Rz decomposition of R(0) R(t)^T (deg)")
    check(worst["qnorm"] < 1e-8, what + ": unit quaternion columns")
    check(worst["alpha"] < 1e-8, what + ": muscle alpha = the experiment's piecewise-linear profile")
    check(worst["lig_r"] < 1e-6, what + ": ligament r from the attachments and the pose (mm)")
    check(worst["lig_f"] < 1e-6, what + ": ligament force by eq. 3.64")
    check(worst["net_f"] < 1e-6 and worst["net_m"] < 1e-6,
          what + ": net force and moment = contact + every string along its line (MC1 frame moment)")


def energy(model, T):
    """Kinetic + ligament + passive muscle energy per row (N mm) and the kinetic part."""
    mc1 = model["bodies"]["mc1"]
    m, I = mc1["mass_t"], np.asarray(mc1["inertia_t_mm2"])
    v, w = T.vec("vx_mm_s", "vy_mm_s", "vz_mm_s"), T.vec("wx_rad_s", "wy_rad_s", "wz_rad_s")
    kin = 0.5 * m * (v ** 2).sum(1) + 0.5 * (I * w ** 2).sum(1)
    E = kin.copy()
    L = model["ligaments"]
    for s in L["strings"]:
        x = np.maximum(T.col(s["name"] + "_deflection_mm"), 0)
        E += s["csa_mm2"] / s["strings"] / L["mean_csa_mm2"] * L["stiffness_N_mm2"] * x ** 3 / 3
    M = model["muscles"]
    c1 = math.log(M["passive_at_strain_0_3"] / M["passive_at_zero_strain"]) / 0.3
    pairs = set()
    for s in M["strings"]:
        if s["pair"]:
            if s["pair"] in pairs:
                continue            # a pair's strain is shared: one potential per pair
            pairs.add(s["pair"])
        c2 = math.log(M["passive_at_zero_strain"] * s["pcsa_mm2"] * M["specific_tension_N_mm2"])
        E += s["l0_mm"] / c1 * np.exp(c1 * T.col(s["name"] + "_strain") + c2)
    return E, kin


def write_json(p, obj):
    with open(p, "w") as fp:
        json.dump(obj, fp)


def bad(args, code, needles, what, outputs=()):
    p = simulate(*args)
    msg = p.stderr.strip()
    ok = p.returncode == code and all(n in msg for n in needles) and msg.startswith("saddle-simulate: ")
    ok = ok and not any(os.path.exists(o) for o in outputs)
    check(ok, "%s: exit %d (want %d), message names %s: %s" % (what, p.returncode, code, needles, msg[:300]))


def main():
    if not os.access(st.exe("simulate"), os.X_OK):
        print("saddle-simulate not built")
        return 77
    if not os.access(st.exe("assemble"), os.X_OK):
        print("SKIP: saddle-assemble not built")
        return 77
    os.makedirs(TMP, exist_ok=True)
    model_path, eq = build_model()
    model = load(model_path)
    if eq is None:
        print("note: saddle-equilibrium not built: runs start from the reference pose, no drift test")
    eq_args = ["--equilibrium", eq] if eq else []
    flexion = os.path.join(EXPERIMENTS, "flexion.json")
    exp = load(flexion)

    # --help and usage errors.
    p = simulate("--help")
    check(p.returncode == 0 and "Usage: saddle-simulate" in p.stdout and "[model: 0.001]" in p.stdout and
          "partial" in p.stdout and "[0.2]" in p.stdout and "[model: 0.05, the thesis's 5e-5 m]" in p.stdout,
          "--help exits 0 with defaults in brackets")
    out = path("usage.csv")
    for args, what in ((["--frobnicate", model_path, flexion, out], "unknown option"),
                       ([model_path, flexion], "two arguments"),
                       (["--rtol", "-1", model_path, flexion, out], "negative --rtol"),
                       (["--jacobian", "exact", model_path, flexion, out], "bad --jacobian"),
                       (["--max-order", "6", model_path, flexion, out], "--max-order 6"),
                       (["--atol-length", "0", model_path, flexion, out], "--atol-length 0"),
                       (["--partial-elements", "yes", model_path, flexion, out], "bad --partial-elements"),
                       (["--start-offset", "1,2", model_path, flexion, out], "short --start-offset")):
        bad(args, 2, [], "usage: " + what, [out])

    # Invalid inputs: exit 3 naming the file (and the muscle), no output.
    def variant(name, change):
        e = json.loads(json.dumps(exp))
        change(e)
        write_json(path(name), e)
        return path(name)
    unknown = variant("unknown-muscle.json", lambda e: e["activations"].update({"XYZ": [[0.1, 0], [0.4, 1]]}))
    bad(eq_args + [model_path, unknown, out], 3, ["unknown-muscle.json", "XYZ"], "unknown muscle", [out])
    knots = variant("bad-knots.json", lambda e: e["activations"].update({"AD": [[0.4, 0], [0.1, 1]]}))
    bad(eq_args + [model_path, knots, out], 3, ["bad-knots.json", "AD", "increase"], "decreasing knot times", [out])
    high = variant("bad-alpha.json", lambda e: e["activations"].update({"OP": [[0.1, 0], [0.4, 1.5]]}))
    bad(eq_args + [model_path, high, out], 3, ["bad-alpha.json", "OP", "[0, 1]"], "alpha above 1", [out])
    typo = variant("bad-override.json", lambda e: e["overrides"].update({"fricton": 0.1}))
    bad(eq_args + [model_path, typo, out], 3, ["bad-override.json", "fricton"], "unknown override", [out])
    nodur = variant("no-duration.json", lambda e: e.pop("duration_s"))
    bad(eq_args + [model_path, nodur, out], 3, ["no-duration.json", "duration_s"], "missing duration", [out])
    broken = json.loads(json.dumps(model))
    broken.pop("integrator")
    bmodel = os.path.join(os.path.dirname(model_path), "broken-model.json")
    write_json(bmodel, broken)
    bad(eq_args + [bmodel, flexion, out], 3, ["broken-model.json", "integrator"], "model without integrator", [out])
    os.remove(bmodel)

    # Every experiment file of data/experiments is valid and complete (SPEC §7.3).
    names = sorted(f[:-5] for f in os.listdir(EXPERIMENTS) if f.endswith(".json"))
    want = (["flexion", "opposition", "circumduction"] + ["single-" + m for m in
            ("FPB", "OP", "APB", "AD", "FPL", "EPL", "APL", "EPB")] +
            ["rom-flexion", "rom-extension", "rom-abduction", "rom-adduction", "flexion-linear",
             "flexion-ligaments-x2", "flexion-ligaments-x4", "flexion-friction-0.001", "flexion-friction-0.03"])
    check(sorted(want) == names, "data/experiments holds the 20 experiments of SPEC §7.3 (%d files)" % len(names))
    for n in names:
        e = load(os.path.join(EXPERIMENTS, n + ".json"))
        p = simulate("--duration", "0.002", *eq_args, model_path, os.path.join(EXPERIMENTS, n + ".json"),
                     path("each.csv"))
        check(p.returncode == 0 and e["name"] == n, "%s: accepted by saddle-simulate (%s)" % (n, p.stderr.strip()))
    circ = load(os.path.join(EXPERIMENTS, "circumduction.json"))
    t_probe = {"EPB": [(0.25, 0.5), (1.35, 0.5), (3.0, 0), (4.5, 1)], "EPL": [(0.95, 0.5), (1.5, 1), (2.05, 0.5)],
               "AD": [(1.65, 0.5), (2.75, 0.5)], "OP": [(2.35, 0.5), (3.45, 0.5)], "APB": [(3.05, 0.5), (4.15, 0.5)]}
    worst = max(abs(alpha_profile(circ["activations"][m], t) - a) for m, v in t_probe.items() for t, a in v)
    check(worst < 1e-9 and circ["duration_s"] == 4.6,
          "circumduction: eq. 4.4-4.5 (t_i = 0.1 + 0.7 i, 0.3 s up, 0.8 s hold, 0.3 s down), 0-4.6 s")

    # A complete run: flexion until just before the phantom's MC1 would leave (0.12 s).
    out, rep = path("flexion.csv"), path("flexion.json")
    partial = path("flexion.partial.csv")
    with open(partial, "w") as fp:
        fp.write("stale\n")
    p = simulate("--duration", "0.12", "--report", rep, *eq_args, model_path, flexion, out)
    check(p.returncode == 0, "flexion 0.12 s: exit 0 (%s)" % p.stderr.strip()[-300:])
    if p.returncode:
        return summary("test_simulate")
    check(not os.path.exists(partial), "a complete run removes a stale OUT.partial.csv")
    T = Table(out)
    check(T.header == expected_header(model), "CSV columns in the shared format's order (%d)" % len(T.header))
    t = T.col("t_s")
    check(len(t) == 121 and np.abs(t - np.arange(121) * 1e-3).max() < 1e-12, "output grid 0, 1 ms, ..., 0.12 s")
    check(np.abs(T.a[0, [T.c["adduction_deg"], T.c["pronation_deg"], T.c["flexion_deg"]]]).max() < 1e-9,
          "all Euler angles 0 at t = 0")
    check_rows(model, exp, T, "flexion 0.12 s")
    r = load(rep)
    last = T.a[-1]
    fin = r["final_deg"]
    check(r["stage"] == "saddle-simulate" and r["experiment"] == "flexion" and r["complete"] is True and
          r["physiological"] is True and r["problems"] == [] and abs(r["sim_s"] - 0.12) < 1e-12,
          "report: complete, physiological, sim_s")
    check(abs(fin["flexion"] - last[T.c["flexion_deg"]]) < 1e-6 and
          abs(fin["adduction"] - last[T.c["adduction_deg"]]) < 1e-6 and
          abs(fin["pronation"] - last[T.c["pronation_deg"]]) < 1e-6, "report: final_deg = the last row")
    wn = np.linalg.norm(T.vec("wx_rad_s", "wy_rad_s", "wz_rad_s"), axis=1)
    vn = np.linalg.norm(T.vec("vx_mm_s", "vy_mm_s", "vz_mm_s"), axis=1)
    pk = r["peaks"]
    check(wn.max() > 0 and abs(pk["angular_speed_rad_s"] - wn.max()) <= 1e-6 * wn.max() and
          abs(pk["angular_speed_at_s"] - t[wn.argmax()]) < 1e-9 and
          abs(pk["speed_mm_s"] - vn.max()) <= 1e-6 * vn.max() and abs(pk["speed_at_s"] - t[vn.argmax()]) < 1e-9,
          "report: peaks = the fastest rows of the CSV (%.4g rad/s at %.3f s, %.4g mm/s at %.3f s)"
          % (pk["angular_speed_rad_s"], pk["angular_speed_at_s"], pk["speed_mm_s"], pk["speed_at_s"]))
    p_last, p0 = last[[T.c["x_mm"], T.c["y_mm"], T.c["z_mm"]]], T.a[0, [T.c["x_mm"], T.c["y_mm"], T.c["z_mm"]]]
    check(abs(r["final_offset_mm"] - np.linalg.norm(p_last - p0)) < 1e-6 and
          np.abs(np.asarray(r["final_position_mm"]) - p_last).max() < 1e-6, "report: final position and offset")
    check(all(r[k] > 0 for k in ("steps", "residual_evals", "jacobian_evals", "contact_evals", "contact_evals_per_s",
                                 "wall_s")) and r["quaternion_norm_drift"] < 1e-9,
          "report: solver counts, contact evaluations per second, |q| drift %.2g < 1e-9" % r["quaternion_norm_drift"])
    check("parameters" in r and r["parameters"]["rtol"] == 5e-5 and r["parameters"]["atol_mm"] == 0.05 and
          r["parameters"]["atol_rad"] == 5e-5 and r["parameters"]["max_step_s"] == 1e-4 and r["overrides"] == {} and
          r["parameters"]["partial_elements"] is False and r["parameters"]["exact_output"] is False and
          r["parameters"]["cache_radius_mm"] == 0.2,
          "report: parameters (SPEC §7.2 tolerances: atol 5e-5 m = 0.05 mm, 5e-5 rad), overrides")
    sv = r["solver"]
    check(sv["cache_warm_elements"] > 0 and sv["cache_cold_elements"] > 0 and
          abs(sv["cache_hit_rate"] - sv["cache_warm_elements"] / (sv["cache_warm_elements"] +
                                                                  sv["cache_cold_elements"])) < 1e-12 and
          sv["cpu_s"] > 0, "report: contact cache counts and hit rate (%.3f), processor time" % sv["cache_hit_rate"])
    print("flexion 0.12 s on the phantom: final flexion %.3f, adduction %.3f, pronation %.3f deg; %d steps, %d "
          "residuals, %d Jacobians, %d contact evaluations in %.2f s (%.0f/s)" % (
              fin["flexion"], fin["adduction"], fin["pronation"], r["steps"], r["residual_evals"],
              r["jacobian_evals"], r["contact_evals"], r["wall_s"], r["contact_evals_per_s"]))
    moved = max(abs(fin["flexion"]), abs(fin["adduction"]), abs(fin["pronation"]))
    check(moved > 0.5, "the muscles move MC1 (%.2f deg)" % moved)
    with open(out, "rb") as fp:
        first = fp.read()
    p = simulate("--duration", "0.12", *eq_args, model_path, flexion, path("flexion2.csv"))
    with open(path("flexion2.csv"), "rb") as fp:
        check(p.returncode == 0 and fp.read() == first, "deterministic: byte-identical CSV from a second run")
    p = simulate("--duration", "0.12", "--threads", "2", *eq_args, model_path, flexion, path("flexion-t2.csv"))
    with open(path("flexion-t2.csv"), "rb") as fp:
        check(p.returncode == 0 and fp.read() == first, "--threads 2 (the contact's elements on two threads): the same bytes")
    p = simulate("--duration", "0.12", "--jacobian", "dq", "--report", path("dq.json"), *eq_args, model_path,
                 flexion, path("dq.csv"))
    Tq = Table(path("dq.csv"))
    R1, t1 = T.pose(len(T.a) - 1)
    R2, t2 = Tq.pose(len(Tq.a) - 1)
    d_deg, d_mm = angdist_deg(R1, R2), np.linalg.norm(t1 - t2)
    print("analytic vs IDA's difference-quotient Jacobian at 0.12 s: %.2g deg, %.2g mm (dq: %d steps, %d "
          "Jacobians, %d contact evaluations)" % (d_deg, d_mm, load(path("dq.json"))["steps"],
                                                  load(path("dq.json"))["jacobian_evals"],
                                                  load(path("dq.json"))["contact_evals"]))
    check(p.returncode == 0 and d_deg < 0.01 and d_mm < 0.005, "both Jacobians give the same motion")
    # Rows from the interpolant (default) against stops on every output time.
    p = simulate("--duration", "0.12", "--exact-output", "--report", path("exact.json"), *eq_args, model_path,
                 flexion, path("exact.csv"))
    Te = Table(path("exact.csv"))
    worst_deg = max(angdist_deg(T.pose(i)[0], Te.pose(i)[0]) for i in range(len(T.a)))
    worst_mm = max(np.linalg.norm(T.pose(i)[1] - Te.pose(i)[1]) for i in range(len(T.a)))
    print("interpolated vs exact output times over 0.12 s: worst %.2g deg, %.2g mm (exact: %d steps, %d contact "
          "evaluations; interpolated: %d, %d)" % (worst_deg, worst_mm, load(path("exact.json"))["steps"],
                                                 load(path("exact.json"))["contact_evals"], r["steps"],
                                                 r["contact_evals"]))
    check(p.returncode == 0 and len(Te.a) == len(T.a) and np.array_equal(Te.a[:, 0], T.a[:, 0]) and
          load(path("exact.json"))["parameters"]["exact_output"] is True and worst_deg < 0.01 and worst_mm < 0.005,
          "interpolated output rows agree with stops on every output time")

    # Overrides: the experiment's, then the command line's.
    lin = os.path.join(EXPERIMENTS, "flexion-linear.json")
    p = simulate("--duration", "0.01", "--report", path("lin.json"), *eq_args, model_path, lin, path("lin.csv"))
    p2 = simulate("--duration", "0.01", "--partial-elements", "on", "--report", path("pe.json"), *eq_args,
                  model_path, lin, path("pe.csv"))
    a0, a1 = Table(path("lin.csv")).a[0, :], Table(path("pe.csv")).a[0, :] if p2.returncode == 0 else None
    check(p2.returncode == 0 and load(path("pe.json"))["parameters"]["partial_elements"] is True and
          a1[T.c["contact_area_mm2"]] != a0[T.c["contact_area_mm2"]],
          "--partial-elements on reaches the contact (report parameters; area at t = 0 %.4f mm^2, off %.4f)" % (
              a1[T.c["contact_area_mm2"]] if a1 is not None else -1, a0[T.c["contact_area_mm2"]]))
    check(p.returncode == 0 and load(path("lin.json"))["parameters"]["contact_law"] == "linear" and
          load(path("lin.json"))["overrides"] == {"contact_law": "linear"}, "the experiment's override applies")
    p = simulate("--duration", "0.01", "--contact-law", "nonlinear", "--ligament-scale", "3", "--report",
                 path("lin.json"), *eq_args, model_path, lin, path("lin.csv"))
    pr = load(path("lin.json"))
    check(p.returncode == 0 and pr["parameters"]["contact_law"] == "nonlinear" and
          abs(pr["parameters"]["ligament_stiffness_N_mm2"] - 3 * model["ligaments"]["stiffness_N_mm2"]) < 1e-12,
          "the command line overrides the experiment")

    # Non-physiological: MC1 started 2.5 mm into TZ.
    out, rep, partial = path("deep.csv"), path("deep.json"), path("deep.partial.csv")
    with open(out, "w") as fp:
        fp.write("stale\n")
    p = simulate("--start-offset", "0,0,0,0,-2.5,0", "--report", rep, *eq_args, model_path, flexion, out)
    r = load(rep) if os.path.exists(rep) else {}
    check(p.returncode == 1 and os.path.exists(partial) and not os.path.exists(out) and
          "penetration" in p.stderr and "partial" in p.stderr,
          "penetration beyond the cartilage: exit 1, OUT.partial.csv kept, stale OUT.csv removed (%s)" % p.stderr.strip())
    check(r.get("physiological") is False and r.get("complete") is False and r.get("problems") and
          r["problems"][0].startswith("t = 0.000 s: penetration") and "(both layers: 2.4 mm)" in r["problems"][0],
          "report: not physiological, the time named, the limit both cartilage layers (2 x 1.2 mm)")
    check(len(Table(partial).a) == 1, "the partial CSV holds the rows computed (1)")

    # Integrator failure: too much work under a 1e-9 s step limit.
    out, partial = path("work.csv"), path("work.partial.csv")
    p = simulate("--no-contact", "--max-step", "1e-9", "--report", path("work.json"), *eq_args, model_path, flexion,
                 out)
    msg = p.stderr.strip()
    check(p.returncode == 1 and "integrator failed at t = " in msg and "IDA_TOO_MUCH_WORK" in msg and
          "position (" in msg and os.path.exists(partial) and not os.path.exists(out),
          "integrator failure: exit 1, time and state named, partial kept: " + msg[:200])
    check(load(path("work.json")).get("complete") is False, "report of the failed run: complete false")

    # Energy (acceptance 3).
    rest = path("rest.json")
    write_json(rest, {"name": "rest", "about": "no activation", "duration_s": 0.5, "activations": {},
                      "overrides": {}, "table": None, "thesis": None})
    # (contact off and a push at the start: a test of the integrator, not a
    # physiological movement, so a muscle's string may pass near its origin
    # (OP's within 0.48 mm, FPL's within 0.02 mm, as the poses changed): the
    # collapse check is off (limit 0); the passive forces are functions of
    # the strings' lengths alone, so energy is conserved through such a pass)
    p = simulate("--no-contact", "--damping", "0", "--friction", "0", "--rtol", "1e-8", "--atol-length", "1e-8",
                 "--atol-angle", "1e-8", "--collapse-length", "0",
                 "--start-offset", "1,-1,2,0.2,-0.1,0.3", "--start-velocity", "5,-3,2,0.5,-0.3,0.4",
                 *eq_args, model_path, rest, path("energy.csv"))
    check(p.returncode == 0, "energy run: exit 0 (%s)" % p.stderr.strip())
    if p.returncode == 0:
        T = Table(path("energy.csv"))
        E, kin = energy(model, T)
        dE = np.abs(E - E[0]).max()
        print("energy: E0 = %.6g N mm, kinetic up to %.4g N mm; max |E - E0| = %.3g N mm (%.2g of E0, %.2g of the "
              "largest kinetic energy)" % (E[0], kin.max(), dE, dE / E[0], dE / kin.max()))
        check(kin.max() > 1 and kin.max() > 10 * kin[0], "energy run: MC1 moves (kinetic energy exchanged)")
        check(dE / E[0] < 1e-4 and dE / kin.max() < 1e-4, "energy conserved to 1e-4 (acceptance 3)")

    # Drift at the equilibrium (acceptance 2).
    if eq:
        p = simulate("--report", path("drift.json"), *eq_args, model_path, rest, path("drift.csv"))
        check(p.returncode == 0, "rest from the equilibrium: exit 0 (%s)" % p.stderr.strip())
        if p.returncode == 0:
            T = Table(path("drift.csv"))
            R0, p0 = T.pose(0)
            deg = max(angdist_deg(R0, T.pose(i)[0]) for i in range(len(T.a)))
            mm = max(np.linalg.norm(T.pose(i)[1] - p0) for i in range(len(T.a)))
            print("drift over 0.5 s at the equilibrium: %.3g deg, %.3g mm" % (deg, mm))
            check(deg < 0.01 and mm < 0.005, "drift < 0.01 deg and < 0.005 mm (acceptance 2)")
            check(load(path("drift.json"))["quaternion_norm_drift"] < 1e-9, "|q| drift < 1e-9 over 0.5 s")
            check_collapse(T, eq_args, model_path, rest)
    if eq:
        shifted = check_attachment_shift(model_path, eq, flexion)
        check_sample_settings(model_path, flexion, shifted)
    return summary("test_simulate")


def check_collapse(T, eq_args, model_path, rest):
    """A muscle string whose attachments come closer than --collapse-length
    stops the run as not physiological, naming it: at rest, a limit just
    above the shortest string's r (from the CSV, whose r the checks above
    verify from the attachments) stops at t = 0, one just below does not."""
    names = [c[:-len("_strain")] for c in T.c if c.endswith("_strain")]
    r0 = {n: T.a[0, T.c[n + "_r_mm"]] for n in names}
    short = min(r0, key=r0.get)
    p = simulate("--duration", "0.01", "--collapse-length", "%.9g" % (r0[short] * 1.001), "--report",
                 path("collapse.json"), *eq_args, model_path, rest, path("collapse.csv"))
    r = load(path("collapse.json"))
    check(p.returncode == 1 and not r["complete"] and r["sim_s"] == 0 and r["problems"] and
          ("muscle %s collapsed" % short) in r["problems"][0],
          "--collapse-length just above %s's %.3f mm at rest: stopped at t = 0 naming it (%s)" %
          (short, r0[short], r["problems"][0] if r["problems"] else ""))
    p = simulate("--duration", "0.01", "--collapse-length", "%.9g" % (r0[short] * 0.999), "--report",
                 path("collapse.json"), *eq_args, model_path, rest, path("collapse.csv"))
    r = load(path("collapse.json"))
    check(p.returncode == 0 and r["complete"] and not r["problems"], "just below it: the run completes")


def assemble_variant(model_path, name, *opts):
    """The pipeline's phantom model assembled again with opts, and its
    static equilibrium: (model, equilibrium), None for what failed."""
    o = os.path.dirname(os.path.dirname(model_path))
    d = path(name)
    os.makedirs(d, exist_ok=True)
    sm, seq = os.path.join(d, "model.json"), os.path.join(d, "equilibrium.json")
    p = st.run("assemble", "--frames", os.path.join(o, "frames.json"), "--pose-tz", os.path.join(o, "poses", "tz.json"),
               "--pose-mc1", os.path.join(o, "poses", "mc1.json"),
               "--tz-cartilage", os.path.join(o, "surfaces", "detail", "tz-cartilage.ply"),
               "--mc1-cartilage", os.path.join(o, "surfaces", "detail", "mc1-cartilage.ply"),
               "--bones", os.path.join(o, "surfaces", "reference"), *opts, "--report", os.path.join(d, "report.json"),
               sm)
    check(p.returncode == 0, "assemble %s: exit 0 (%s)" % (" ".join(opts), p.stderr.strip()))
    if p.returncode:
        return None, None
    p = st.run("equilibrium", sm, seq)
    check(p.returncode == 0, "%s: a static equilibrium (%s)" % (" ".join(opts), p.stderr.strip()))
    return sm, (seq if p.returncode == 0 else None)


def check_sample_settings(model_path, flexion, shifted):
    """The sample phantom's settings (data/subjects/phantom.json: the TZ
    shift apex, then the MC1 shift auto): the whole flexion (0.5 s) runs
    in the joint and MC1 comes to rest near the thesis's full flexion
    (Table 4.5: 26.36 deg) without a fast turn; with the MC1 shift alone
    MC1 swings through the joint at tens of rad/s."""
    want = load(os.path.join(SRC, "data", "subjects", "phantom.json"))["model"]
    check(want == {"tz_attachment_shift": "apex", "mc1_attachment_shift": "auto"},
          "the sample phantom's settings: TZ shift apex, MC1 shift auto")
    apex = assemble_variant(model_path, "apex", "--tz-attachment-shift", "apex", "--mc1-attachment-shift", "auto")
    runs = {}
    for name, (sm, seq) in (("apex", apex), ("shifted", shifted)):
        if not seq:
            return
        simulate("--report", path(name + "-full.json"), "--equilibrium", seq, sm, flexion, path(name + "-full.csv"))
        runs[name] = load(path(name + "-full.json")), Table(path(name + "-full.csv"))
    (r, T), (r0, _) = runs["apex"], runs["shifted"]
    g = T.a[:, T.c["flexion_deg"]]
    late = g[T.a[:, 0] >= 0.42]
    check(r["complete"] and r["physiological"] and r["solver"]["max_penetration_mm"] < 2.0 and
          20 < r["final_deg"]["flexion"] < 35 and r["peaks"]["angular_speed_rad_s"] < 20 and
          late.max() - late.min() < 0.5,
          "sample settings: the whole flexion in the joint (deepest penetration %.2f mm), MC1 at rest at %.2f deg "
          "flexion (thesis 26.36; %.3f deg of change after 0.42 s), fastest turn %.1f rad/s"
          % (r["solver"]["max_penetration_mm"], r["final_deg"]["flexion"], late.max() - late.min(),
             r["peaks"]["angular_speed_rad_s"]))
    check(r0["peaks"]["angular_speed_rad_s"] > 3 * r["peaks"]["angular_speed_rad_s"],
          "the MC1 shift alone: MC1 swings through the joint at %.1f rad/s" % r0["peaks"]["angular_speed_rad_s"])


def check_attachment_shift(model_path, eq, flexion):
    """The phantom's whole MC1 puts SPEC §6.4's distal attachments mid-shaft:
    under the flexors MC1 tips out of the joint (t ~ 0.15 s). With the
    distal attachments shifted (--mc1-attachment-shift auto) it stays in
    the joint. Returns that model and its equilibrium."""
    p = simulate("--duration", "0.3", "--report", path("tip.json"), "--equilibrium", eq, model_path, flexion,
                 path("tip.csv"))
    r = load(path("tip.json"))
    check(p.returncode == 1 and not r["complete"] and "left the joint" in r["problems"][0] and 0.13 < r["sim_s"] < 0.2,
          "SPEC's attachments on the whole phantom MC1: flexion tips MC1 out of the joint at t = %.3f s (%s)"
          % (r["sim_s"], r["problems"][0] if r["problems"] else ""))
    sm, seq = assemble_variant(model_path, "shifted", "--mc1-attachment-shift", "auto")
    if not seq:
        return sm, seq
    p = simulate("--duration", "0.3", "--report", path("shifted.json"), "--equilibrium", seq, sm, flexion,
                 path("shifted.csv"))
    r = load(path("shifted.json"))
    check(p.returncode == 0 and r["complete"] and r["solver"]["max_penetration_mm"] < 2.4
          and r["final_deg"]["flexion"] > 20,
          "shifted attachments: flexion runs its 0.3 s in the joint (flexion %.1f deg, deepest penetration %.2f mm)"
          % (r["final_deg"]["flexion"], r["solver"]["max_penetration_mm"]))
    # Table 3.5's meaning, from the geometry alone: the flexors lie palmar (x > 0) and turn
    # MC1's long axis towards +x, and that is flexion (+)
    T = Table(path("shifted.csv"))
    (R0, _), (R1, _) = T.pose(0), T.pose(len(T.a) - 1)
    turn = math.degrees(math.atan2(R1[0, 1], R1[1, 1]) - math.atan2(R0[0, 1], R0[1, 1]))
    check(turn > 20 and T.a[-1, T.c["flexion_deg"]] > 20,
          "shifted attachments: the flexors turn MC1's long axis palmar (%+.1f deg in the x-y plane) and that reads "
          "as flexion (%+.1f deg)" % (turn, T.a[-1, T.c["flexion_deg"]]))
    check_collapse_chord(T, load(sm), seq, sm, flexion)
    return sm, seq


def segment_dist(p, a, b):
    e = b - a
    t = np.clip(np.dot(p - a, e) / np.dot(e, e), 0, 1) if np.dot(e, e) > 0 else 0
    return float(np.linalg.norm(p - a - t * e))


def check_collapse_chord(T, model, eq, model_path, flexion):
    """The collapse check looks along the chord of each MC1 point's path
    between output rows, not only at the rows: from the CSV's poses and the
    model's attachments (computed here), the muscle string and row interval
    whose chord comes closest to its proximal point; a --collapse-length
    between that chord distance and the string's distances at the rows
    stops the run at the interval's end, naming it, with that distance."""
    best = None
    for sdef in model["muscles"]["strings"]:
        p, dist = np.array(sdef["prox"]), np.array(sdef["dist"])
        X = [R @ dist + t for R, t in (T.pose(i) for i in range(len(T.a)))]
        for i in range(1, len(X)):
            c = segment_dist(p, X[i - 1], X[i])
            ends = min(np.linalg.norm(X[i - 1] - p), np.linalg.norm(X[i] - p))
            if best is None or c < best[0]:
                best = (c, ends, sdef["name"], T.a[i, T.c["t_s"]])
    c, ends, name, t_end = best
    if not ends - c > 0.01:
        check(True, "collapse along the chord: no chord passes its point closer than its rows (%.3f vs %.3f mm): "
              "not tested on this run" % (c, ends))
        return
    limit = 0.5 * (c + ends)
    p = simulate("--duration", "0.3", "--collapse-length", "%.9g" % limit, "--report", path("chord.json"),
                 "--equilibrium", eq, model_path, flexion, path("chord.csv"))
    r = load(path("chord.json"))
    said = r["problems"][0] if r["problems"] else ""
    num = float(said.split("within ")[1].split(" mm")[0]) if "within " in said else float("nan")
    check(p.returncode == 1 and abs(r["sim_s"] - t_end) < 1e-9 and ("muscle %s collapsed" % name) in said and
          abs(num - c) < 1e-3 * max(c, 1),
          "collapse along the chord: %s's MC1 point passes %.3f mm from its proximal point between rows (%.3f at "
          "the rows); a limit of %.3f mm stops the run at t = %.3f s naming it (%s)" % (name, c, ends, limit, t_end,
                                                                                    said))


if __name__ == "__main__":
    sys.exit(main())
