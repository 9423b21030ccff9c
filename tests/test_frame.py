"""saddle-frame (SPEC §4; issue 4 acceptance 1, 3, 5) on surfaces made as
pipeline/Makefile makes them (saddle-ingest, then per bone saddle-smooth
--box 7, saddle-isosurface, saddle-correct, saddle-laplace --iterations 3).

Phantom (seeds 1-9, with and without 5 % boundary noise; seeds 4 and 5
were 3.2 and 2.4 deg off with the quadric of eq. 3.27 alone in a symmetric
window, 0.36 and 0.38 deg with the quartic terms), fitted with the quartic
terms on V_S completed mirror-symmetric along the concave direction
(--complete mirror; without it the origin lies -0.19 mm off along z_TZ on
average and 6 of the 18 miss 0.3 mm): the TZ frame's origin within 0.3 mm
of truth.json's, its axes within 1.5 deg, r within 5 % of rho; MC1 (and
MC2, MC3) within 1 deg and 0.2 mm of the PCA of the analytic
bones; right-handed frames; the sign rules of SPEC §4 checked from the
meshes; the paraboloid's coefficients and convergence figures; the
articular patch (--patch) one connected piece near and facing MC1.
Seed 1's V_S moved onto the analytic saddle: origin within 0.005 mm, r
within 0.005 mm; a third-order error c z^3 added there moves the origin
along z_TZ only, 11.6 mm per 1e-3 mm^-2 of c (+-10 %).
A voxelised ball as TZ (convex-convex) is reported `saddle: false`, a
voxelised ellipsoid of revolution as MC3 `ambiguous: true`, a tiny selection
is flagged. Real bones (../shared/data/opensim-hand, voxelised by
scripts/real-subject): frames exist and are right-handed, the TZ patch is a
single piece facing MC1 and a saddle, with the default fit and with the
phantom's (where the completion moves the origin under 0.2 mm); a left-hand
copy (mirrored reference volume, ingested with --side left) gives the same
frames with both. Stage conventions:
--help, exit 2 on usage errors, 3 on invalid data (no output left),
deterministic bytes, the --report side file."""
import json
import os
import subprocess
import sys

import numpy as np
import nibabel as nib
from scipy.spatial import cKDTree

import surface_tools as st

TMP = os.path.join(os.environ.get("SADDLE_TMP", "/tmp"), "test_frame")
SHARED = os.environ.get("SADDLE_SHARED", os.path.join(os.path.dirname(__file__), "..", "..", "shared"))
SOURCE = os.environ.get("SADDLE_SOURCE", os.path.join(os.path.dirname(__file__), ".."))
BONES = ("tz", "mc1", "mc2", "mc3")
LABEL = {"tz": 1, "mc1": 2, "mc2": 3, "mc3": 4}
TRUTH_KEY = {"TZ": "tz_frame", "MC1": "mc1_frame", "MC2": "mc2_frame", "MC3": "mc3_frame"}
failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what, flush=True)
    if not cond:
        failures.append(what)


def stage(verb, *args):
    r = st.run(verb, *args)
    if r.returncode != 0:
        print("saddle-%s %s\n%s" % (verb, " ".join(map(str, args)), r.stderr))
        raise SystemExit("saddle-%s failed with exit %d" % (verb, r.returncode))
    return r


def surfaces(volume, outdir, bones=BONES):
    """Reference surfaces as pipeline/Makefile makes them."""
    os.makedirs(outdir, exist_ok=True)
    for b in bones:
        sm, raw, corr = (os.path.join(outdir, b + s) for s in ("-smooth.nii.gz", "-raw.ply", "-corrected.ply"))
        stage("smooth", "--label", LABEL[b], "--box", 7, volume, sm)
        stage("isosurface", "--level", 0.5, sm, raw)
        stage("correct", "--label", LABEL[b], volume, raw, corr)
        stage("laplace", "--iterations", 3, corr, os.path.join(outdir, b + ".ply"))
        for f in (sm, raw, corr):
            os.remove(f)


# The phantom's TZ is fitted with the quartic terms in all of V_S (the default,
# eq. 3.27's quadric in a symmetric window, reads 3.2 deg on seed 4 and
# 3.8 deg on seed 8 with noise), completed mirror-symmetric along the concave
# direction (fit/patch_mirror.h); the real bones with the default and with
# that. The exact-surface case fits V_S as it is (QUARTIC).
QUARTIC = ("--terms", "quartic", "--window", "off")
COMPLETE = QUARTIC + ("--complete", "mirror")


def run_frame(d, *opts, out="frame.json"):
    args = list(opts) + ["--patch", os.path.join(d, "patch.ply"), "--fitted-patch", os.path.join(d, "fitted.ply"),
                         "--report", os.path.join(d, "frame-report.json")]
    args += [os.path.join(d, b + ".ply") for b in BONES] + [os.path.join(d, out)]
    stage("frame", *args)
    with open(os.path.join(d, out)) as fp:
        return json.load(fp)


def angle_deg(a, b):
    c = np.clip(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0)
    return float(np.degrees(np.arccos(c)))


def euler_matrix(al, be, ga):
    a, b, g = np.radians([al, be, ga])
    rx = np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])
    ry = np.array([[np.cos(b), 0, np.sin(b)], [0, 1, 0], [-np.sin(b), 0, np.cos(b)]])
    rz = np.array([[np.cos(g), -np.sin(g), 0], [np.sin(g), np.cos(g), 0], [0, 0, 1]])
    return rx @ ry @ rz


def surface_centroid(v, f):
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    area = 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)
    return (area[:, None] * (a + b + c) / 3).sum(0) / area.sum()


def components(f, n):
    """Connected components of a face set (through shared vertices)."""
    parent = np.arange(n)

    def find(x):
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for t in f:
        r0 = find(t[0])
        for k in (1, 2):
            rk = find(t[k])
            if rk != r0:
                parent[rk] = r0
    return len({find(i) for i in np.unique(f)})


def check_conventions(name, d, fr):
    """Right-handedness, matrix/axes/euler consistency and the sign rules of
    SPEC §4, recomputed from the meshes."""
    mesh = {b: st.read_ply(os.path.join(d, b + ".ply")) for b in BONES}
    cen = {b: surface_centroid(*mesh[b]) for b in BONES}
    dd = cen["mc1"] - cen["tz"]
    dd /= np.linalg.norm(dd)
    uu = cen["mc2"] - cen["mc1"]
    uu /= np.linalg.norm(uu)
    pp = np.cross(dd, uu)
    pp /= np.linalg.norm(pp)
    an = fr["anatomical"]
    check(np.allclose(an["distal"], dd, atol=1e-9) and np.allclose(an["palmar"], pp, atol=1e-9),
          "%s: helpers d, p = unit(d x u) from the surface centroids" % name)
    ok_hand = ok_mat = ok_eul = True
    for b in ("TZ", "MC1", "MC2", "MC3"):
        m = np.array(fr[b]["matrix"])
        ax = np.array(fr[b]["axes"])
        R = m[:3, :3]
        ok_hand &= abs(np.linalg.det(R) - 1) < 1e-9 and np.allclose(R.T @ R, np.eye(3), atol=1e-9)
        ok_hand &= np.allclose(np.cross(ax[0], ax[1]), ax[2], atol=1e-9)
        ok_mat &= np.allclose(R, ax.T, atol=0) and np.allclose(m[:3, 3], fr[b]["origin"], atol=0)
        ok_mat &= np.allclose(m[3], [0, 0, 0, 1])
        e = fr[b]["euler_deg"]
        ok_eul &= np.allclose(euler_matrix(e["alpha"], e["beta"], e["gamma"]), R, atol=1e-9)
    check(ok_hand, "%s: every frame right-handed (det +1, z = x x y)" % name)
    check(ok_mat, "%s: matrix = [x y z origin; 0 0 0 1] of axes and origin" % name)
    check(ok_eul, "%s: euler_deg reproduces the rotation as Rx Ry Rz" % name)
    tz = np.array(fr["TZ"]["axes"])
    check(np.dot(tz[0], pp) > 0, "%s: TZ x palmar (x.p > 0)" % name)
    pv, pf = st.read_ply(os.path.join(d, "patch.ply"))
    nrm = st.vertex_normals(*mesh["tz"])
    tree_tz = cKDTree(mesh["tz"][0])
    _, idx = tree_tz.query(pv)
    check(np.dot(nrm[idx].mean(0), tz[1]) > 0, "%s: TZ y = z_P points out of the bone (along the patch normals)" % name)
    signs = True
    for b in ("MC1", "MC2", "MC3"):
        ax = np.array(fr[b]["axes"])
        c = np.array(fr[b]["origin"])
        v = mesh[b.lower()][0]
        s = (v - c) @ ax[1]
        lo, hi = c + s.min() * ax[1], c + s.max() * ax[1]
        signs &= np.linalg.norm(lo - cen["tz"]) < np.linalg.norm(hi - cen["tz"])
        ref = tz[0] if b == "MC1" else pp
        signs &= np.dot(ax[0], ref) > 0
    check(signs, "%s: MC y away from the carpus (the end nearer the TZ centroid on -y), "
          "x.x_TZ > 0 for MC1, x.p > 0 for MC2/MC3" % name)
    return mesh


def check_patch(name, d, fr, mesh):
    """The articular patch V_S: one connected piece, within the select
    distance of MC1 and facing it."""
    pv, pf = st.read_ply(os.path.join(d, "patch.ply"))
    sel = fr["TZ"]["selection"]
    check(len(pv) == sel["vertices"] and components(pf, len(pv)) == 1,
          "%s: the articular patch is one connected piece of %d vertices" % (name, len(pv)))
    mv, mf = mesh["mc1"]
    # the nearest point of MC1's triangles, approximated from below by a
    # dense sampling of them (vertices and edge midpoints and centroids)
    samples = np.concatenate([mv, (mv[mf[:, 0]] + mv[mf[:, 1]]) / 2, (mv[mf[:, 1]] + mv[mf[:, 2]]) / 2,
                              (mv[mf[:, 2]] + mv[mf[:, 0]]) / 2, mv[mf].mean(1)])
    dist, idx = cKDTree(samples).query(pv)
    nrm = st.vertex_normals(*mesh["tz"])
    _, vi = cKDTree(mesh["tz"][0]).query(pv)
    facing = np.einsum("ij,ij->i", samples[idx] - pv, nrm[vi]) > 0
    check(dist.max() <= sel["select_distance_mm"] + 0.1 and abs(dist.min() - sel["min_distance_mm"]) < 0.1,
          "%s: patch within the select distance %.3f mm of MC1 (max %.3f; smallest %.3f vs %.3f)"
          % (name, sel["select_distance_mm"], dist.max(), dist.min(), sel["min_distance_mm"]))
    check(facing.mean() > 0.99, "%s: the patch faces MC1 (%.1f %% of its vertices)" % (name, 100 * facing.mean()))


def phantom_case(seed, noise):
    name = "phantom seed %d%s" % (seed, " noise %g" % noise if noise else "")
    d = os.path.join(TMP, "phantom-%d-%g" % (seed, noise))
    args = ["--seed", seed] + (["--noise", noise] if noise else [])
    stage("phantom", *args, os.path.join(d, "subject"))
    vol = os.path.join(d, "reference.nii.gz")
    stage("ingest", "--bones", "tz,mc1,mc2,mc3", os.path.join(d, "subject", "reference.nii.gz"), vol)
    surfaces(vol, d)
    fr = run_frame(d, *COMPLETE)
    with open(os.path.join(d, "subject", "truth.json")) as fp:
        truth = json.load(fp)
    res = {}
    for b, k in TRUTH_KEY.items():
        m, t = np.array(fr[b]["matrix"]), np.array(truth[k])
        res[b] = (float(np.linalg.norm(m[:3, 3] - t[:3, 3])), max(angle_deg(m[:3, i], t[:3, i]) for i in range(3)))
    tz = fr["TZ"]
    rho = truth["rho"]
    loc = (np.array(tz["origin"]) - np.array(truth["tz_frame"])[:3, 3]) @ np.array(truth["tz_frame"])[:3, :3]
    print("%s: TZ origin %.3f mm (in the true frame %s), axes %.2f deg, r %.3f (eq. 3.32 %.3f) vs rho %g; "
          "MC1 %.3f mm %.2f deg, MC2 %.3f mm %.2f deg, MC3 %.3f mm %.2f deg"
          % (name, res["TZ"][0], np.round(loc, 3), res["TZ"][1], tz["r"], tz["r_paraboloid"], rho,
             res["MC1"][0], res["MC1"][1], res["MC2"][0], res["MC2"][1], res["MC3"][0], res["MC3"][1]), flush=True)
    # The origin's error along z_TZ (the concave direction) is where the
    # paraboloid's vertex sits along the concave parabola, which only the
    # third-order shape of the patch decides (see fit/paraboloid.h and
    # exact_surface_case). V_S alone reaches |z| ~ 9.6 mm, further on one
    # side than the other, into the rounded edge of the TZ block where the
    # surface leaves the analytic saddle: fitted on it the origin lies -0.36
    # to +0.13 mm off along z_TZ (mean -0.19). Completed mirror-symmetric
    # it is -0.22 to +0.16 mm off (mean 0.00, SD 0.07).
    check(res["TZ"][0] <= 0.3, "%s: TZ origin within 0.3 mm of truth (%.3f; in the true frame %s)"
          % (name, res["TZ"][0], np.round(loc, 3)))
    comp = tz["selection"]["completion"]
    check(comp["mirror_concave"] and tz["selection"]["vertices"] < comp["vertices"] < 1.2 * tz["selection"]["vertices"],
          "%s: V_S (%d vertices) completed by a few per cent (%d)" % (name, tz["selection"]["vertices"],
                                                                    comp["vertices"]))
    pv, _ = st.read_ply(os.path.join(d, "patch.ply"))
    fv, ff = st.read_ply(os.path.join(d, "fitted.ply"))
    dist, _ = cKDTree(fv).query(pv)
    check(len(fv) == comp["vertices"] and len(ff) == comp["faces"] and dist.max() == 0 and components(ff, len(fv)) == 1,
          "%s: --fitted-patch: the completed patch, one piece of %d vertices holding V_S's" % (name, len(fv)))
    check(res["TZ"][1] <= 1.5, "%s: TZ axes within 1.5 deg of truth (acceptance: 2 deg) (%.2f)" % (name, res["TZ"][1]))
    check(tz["paraboloid"]["terms"] == "quartic" and not tz["selection"]["window_used"],
          "%s: the quartic fit (--terms quartic --window off): quartic terms, every vertex" % name)
    check(abs(tz["r"] - rho) <= 0.05 * rho, "%s: r = %.3f within 5 %% of rho = %g" % (name, tz["r"], rho))
    # V_S as selected, not completed: eq. 3.32's r (the completed patch's
    # far rim, where the block rounds off, curves its p_a: up to 5.5 % large),
    # and the origin without the completion, for comparison
    fq = run_frame(d, *QUARTIC, out="frame-quartic.json")["TZ"]
    check(abs(fq["r_paraboloid"] - rho) <= 0.05 * rho,
          "%s: eq. 3.32's r = %.3f on V_S also within 5 %%" % (name, fq["r_paraboloid"]))
    print("%s: on V_S as selected (%s) the TZ origin is %.3f mm off, along z_TZ %.3f"
          % (name, " ".join(QUARTIC), np.linalg.norm(np.array(fq["origin"]) - np.array(truth["tz_frame"])[:3, 3]),
             (np.array(fq["origin"]) - np.array(truth["tz_frame"])[:3, 3]) @ np.array(truth["tz_frame"])[:3, 2]))
    for b in ("MC1", "MC2", "MC3"):
        check(res[b][0] <= 0.2 and res[b][1] <= 1.0,
              "%s: %s within 0.2 mm and 1 deg of the analytic PCA (%.3f mm, %.2f deg)" % (name, b, *res[b]))
    q = tz["paraboloid"]["coefficients"]
    check(tz["saddle"] and q["p_a"] < 0 < q["p_c"], "%s: TZ is a saddle, p_a < 0 < p_c" % name)
    check(max(abs(q[k]) for k in ("p_b", "p_d", "p_e", "p_f")) < 1e-9,
          "%s: p_b, p_d, p_e, p_f driven to 0 (eq. 3.30-3.31)" % name)
    cv = tz["convergence"]
    check(cv["converged"] and cv["restart_move_mm"] < 1e-6 and cv["restart_turn_rad"] < 1e-6,
          "%s: converged; a restart 0.9 mm / 3 deg away ends within 1e-6 (%.1e mm, %.1e rad)"
          % (name, cv["restart_move_mm"], cv["restart_turn_rad"]))
    check(not any(fr[b]["ambiguous"] for b in ("TZ", "MC1", "MC2", "MC3")), "%s: nothing flagged ambiguous" % name)
    mesh = check_conventions(name, d, fr)
    check_patch(name, d, fr, mesh)
    return d, fr, truth, res["TZ"][0] <= 0.3


def exact_surface_case(d, truth):
    """Seed 1's articular vertices V_S put on the analytic saddle y =
    sqrt(rho^2 - x^2) + z^2/(2 kappa) (true frame), then with c z^3 added: the
    fit recovers the true origin from the exact surface, and a third-order
    error moves it along z_TZ only, by about 11.6 mm per 1e-3 mm^-2 of c (the
    tilt and the shift along the concave direction are the same quadric; only
    the parabolic, not circular, concave profile tells them apart). That is
    why the marching-cubes surfaces' few micrometres of cubic error decide the
    origin's place along z_TZ above."""
    name = "exact surface"
    M = np.array(truth["tz_frame"])
    R, o = M[:3, :3], M[:3, 3]
    rho, kappa = truth["rho"], truth["kappa"]
    v, f = st.read_ply(os.path.join(d, "tz.ply"))
    pv, _ = st.read_ply(os.path.join(d, "patch.ply"))
    dist, idx = cKDTree(v).query(pv)
    check(dist.max() < 1e-9, "%s: the patch's vertices are TZ vertices" % name)
    sel = os.path.join(d, "exact-selection.json")
    with open(sel, "w") as fp:
        json.dump({"vertices": [int(i) for i in idx]}, fp)
    p = (v[idx] - o) @ R
    shift = {}
    for c in (0.0, 1e-5, -1e-5):
        q = p.copy()
        q[:, 1] = np.sqrt(rho * rho - q[:, 0] ** 2) + q[:, 2] ** 2 / (2 * kappa) + c * q[:, 2] ** 3
        w = v.copy()
        w[idx] = q @ R.T + o
        st.write_ply(os.path.join(d, "tz-exact.ply"), w, f)
        args = ["--select-vertices", sel] + list(QUARTIC) + [os.path.join(d, "tz-exact.ply")]
        args += [os.path.join(d, b + ".ply") for b in BONES[1:]] + [os.path.join(d, "frame-exact.json")]
        stage("frame", *args)
        with open(os.path.join(d, "frame-exact.json")) as fp:
            tz = json.load(fp)["TZ"]
        shift[c] = (np.array(tz["origin"]) - o) @ R
        print("%s: c = %+.0e mm^-2: origin off by %s mm (true frame), r %.4f"
              % (name, c, np.round(shift[c], 4), tz["r"]), flush=True)
        if c == 0.0:
            check(np.linalg.norm(shift[c]) < 0.005 and abs(tz["r"] - rho) < 0.005,
                  "%s: origin within 0.005 mm and r within 0.005 mm of the truth (%.4f, %.4f)"
                  % (name, np.linalg.norm(shift[c]), tz["r"]))
    for c in (1e-5, -1e-5):
        dz = shift[c][2] - shift[0.0][2]
        check(abs(dz / c - 11.6e3) < 0.1 * 11.6e3 and max(abs(shift[c][:2] - shift[0.0][:2])) < 0.01,
              "%s: c = %+.0e moves the origin along z_TZ by %.3f mm (11.6 mm per 1e-3 +-10 %%), "
              "along x_TZ, y_TZ under 0.01 mm" % (name, c, dz))


def synthetic_case(base_dir, truth):
    """The seed-1 reference volume with TZ replaced by a ball (no saddle)
    and MC3 by an ellipsoid of revolution (near-symmetric)."""
    d = os.path.join(TMP, "synthetic")
    os.makedirs(d, exist_ok=True)
    img = nib.load(os.path.join(base_dir, "reference.nii.gz"))
    lab = np.asarray(img.dataobj).astype(np.uint8)
    aff = img.affine
    place = np.array(truth["reference_placement"])          # phantom -> image mm
    g = truth["geometry"]["MC3"]
    axis = np.array(g["axis"]) / np.linalg.norm(g["axis"])
    centre = np.array(g["base"]) + 30.0 * axis
    lab[lab == 1] = 0
    lab[lab == 4] = 0
    jk = np.stack(np.meshgrid(np.arange(lab.shape[1]), np.arange(lab.shape[2]), indexing="ij"), -1).reshape(-1, 2)
    for i in range(lab.shape[0]):                           # slice by slice: little memory
        ijk = np.column_stack([np.full(len(jk), i), jk])
        mm = ijk @ aff[:3, :3].T + aff[:3, 3]
        ph = (mm - place[:3, 3]) @ place[:3, :3]            # image mm -> phantom coordinates
        sl = lab[i].reshape(-1)
        sl[np.linalg.norm(ph - [0.0, 11.0, 0.0], axis=1) <= 9.0] = 1      # ball: top at y = 20
        rel = ph - centre
        along = rel @ axis
        across = np.linalg.norm(rel - np.outer(along, axis), axis=1)
        sl[(along / 30.0) ** 2 + (across / 4.5) ** 2 <= 1.0] = 4        # ellipsoid of revolution
        lab[i] = sl.reshape(lab.shape[1:])
    flat = lab
    out = os.path.join(d, "reference.nii.gz")
    nib.save(nib.Nifti1Image(flat.reshape(lab.shape), aff, img.header), out)
    surfaces(out, d, ("tz", "mc3"))
    for b in ("mc1", "mc2"):
        if os.path.exists(os.path.join(d, b + ".ply")):
            os.remove(os.path.join(d, b + ".ply"))
        os.link(os.path.join(base_dir, b + ".ply"), os.path.join(d, b + ".ply"))
    fr = run_frame(d)
    tz, mc3 = fr["TZ"], fr["MC3"]
    print("ball TZ: saddle %s (%s); p_a %.4g p_c %.4g" % (tz["saddle"], tz.get("saddle_why"),
          tz["paraboloid"]["coefficients"]["p_a"], tz["paraboloid"]["coefficients"]["p_c"]))
    print("ellipsoid MC3: eigenvalues %s, ambiguous %s: %s" % (np.round(mc3["eigenvalues_mm2"], 3), mc3["ambiguous"],
                                                               mc3.get("why")))
    check(tz["saddle"] is False and "convex in both directions" in tz["saddle_why"] and tz["ambiguous"],
          "a ball as TZ: saddle: false, with why (convex-convex)")
    check(any("not a saddle" in w for w in tz["warnings"]), "the ball's report warns 'not a saddle'")
    check(mc3["ambiguous"] is True and "e2" in mc3["why"] and "e3" in mc3["why"],
          "a voxelised ellipsoid of revolution as MC3: ambiguous: true, why names e2 and e3")
    check(not fr["MC1"]["ambiguous"] and not fr["MC2"]["ambiguous"], "MC1, MC2 of the same subject not ambiguous")
    check_conventions("synthetic", d, fr)


def small_selection(d, fr):
    o = fr["TZ"]["paraboloid"]["origin"]
    out = run_frame(d, "--select-sphere", "%r,%r,%r,1.0" % tuple(o), out="frame-small.json")
    tz = out["TZ"]
    check(tz["selection"]["mode"] == "sphere" and tz["selection"]["vertices"] < 100 and tz["ambiguous"]
          and "only %d articular vertices" % tz["selection"]["vertices"] in tz["why"],
          "a 1 mm sphere selection (%d vertices): ambiguous: true, 'only N articular vertices'"
          % tz["selection"]["vertices"])


def real_case():
    meshes = os.path.join(SHARED, "data", "opensim-hand")
    if not os.path.isdir(meshes):
        print("SKIP real bones: %s is absent" % meshes)
        return
    d = os.path.join(TMP, "real")
    subj = os.path.join(d, "subject")
    r = subprocess.run([os.path.join(SOURCE, "scripts", "real-subject"), st.BIN, meshes, subj],
                       capture_output=True, text=True)
    if r.returncode:
        raise SystemExit("scripts/real-subject failed: " + r.stderr)
    vol = os.path.join(d, "reference.nii.gz")
    stage("ingest", "--bones", "tz,mc1,mc2,mc3", os.path.join(subj, "reference.nii.gz"), vol)
    surfaces(vol, d)
    fr = run_frame(d)
    tz = fr["TZ"]
    print("real bones: TZ r %.3f mm (eq. 3.32: %.3f), p_a %.4g p_c %.4g, patch %d vertices %.1f mm^2, "
          "rms %.3f mm, warnings %s" % (tz["r"], tz["r_paraboloid"], tz["paraboloid"]["coefficients"]["p_a"],
                                        tz["paraboloid"]["coefficients"]["p_c"], tz["selection"]["vertices"],
                                        tz["selection"]["area_mm2"], tz["paraboloid"]["rms_mm"], tz["warnings"]))
    for b in ("MC1", "MC2", "MC3"):
        print("real bones: %s eigenvalues %s, ambiguous %s" % (b, np.round(fr[b]["eigenvalues_mm2"], 2),
                                                                fr[b]["ambiguous"]))
    check(tz["saddle"] is True, "real bones: the TZ patch is a saddle (r = %.2f mm)" % tz["r"])
    check(tz["convergence"]["restart_move_mm"] < 1e-6, "real bones: the TZ search converged (restart %.1e mm)"
          % tz["convergence"]["restart_move_mm"])
    mesh = check_conventions("real bones", d, fr)
    check_patch("real bones", d, fr, mesh)
    # the phantom's fit on the real TZ: the completion is a small change there
    fq = run_frame(d, *QUARTIC, out="frame-quartic.json")
    fc = run_frame(d, *COMPLETE, out="frame-complete.json")
    tq, tc = fq["TZ"], fc["TZ"]
    move = float(np.linalg.norm(np.array(tc["origin"]) - np.array(tq["origin"])))
    turn = max(angle_deg(np.array(tc["axes"])[i], np.array(tq["axes"])[i]) for i in range(3))
    print("real bones, %s: TZ r %.3f, origin moved %.3f mm and axes %.2f deg by the completion (V_S %d -> %d "
          "vertices), warnings %s" % (" ".join(COMPLETE), tc["r"], move, turn, tc["selection"]["vertices"],
                                      tc["selection"]["completion"]["vertices"], tc["warnings"]))
    check(tc["saddle"] and not tc["ambiguous"] and tc["convergence"]["restart_move_mm"] < 1e-6,
          "real bones, completed: a saddle, nothing ambiguous, converged (restart %.1e mm)"
          % tc["convergence"]["restart_move_mm"])
    check(tc["selection"]["vertices"] < tc["selection"]["completion"]["vertices"] < 1.3 * tc["selection"]["vertices"]
          and move < 0.2 and turn < 2.0 and abs(tc["r"] - tq["r"]) < 0.05 * tq["r"],
          "real bones: the completion changes the quartic fit a little (%.3f mm, %.2f deg, r %.3f -> %.3f)"
          % (move, turn, tq["r"], tc["r"]))
    check_conventions("real bones, completed", d, fc)

    # left hand: the same scan mirrored (x -> -x in scanner space, the data
    # flipped along i so that the voxel order differs too), ingested as left
    img = nib.load(os.path.join(subj, "reference.nii.gz"))
    data = np.asarray(img.dataobj)[::-1].copy()
    flip = np.eye(4)
    flip[0, 0], flip[0, 3] = -1, data.shape[0] - 1
    aff = np.diag([-1.0, 1, 1, 1]) @ img.affine @ flip
    dl = os.path.join(TMP, "real-left")
    os.makedirs(dl, exist_ok=True)
    left = os.path.join(dl, "left.nii.gz")
    nib.save(nib.Nifti1Image(data, aff), left)
    voll = os.path.join(dl, "reference.nii.gz")
    stage("ingest", "--bones", "tz,mc1,mc2,mc3", "--side", "left", left, voll)
    surfaces(voll, dl)
    fl = run_frame(dl)
    do = max(np.linalg.norm(np.array(fl[b]["origin"]) - np.array(fr[b]["origin"])) for b in TRUTH_KEY)
    da = max(angle_deg(np.array(fl[b]["axes"])[i], np.array(fr[b]["axes"])[i]) for b in TRUTH_KEY for i in range(3))
    dr = abs(fl["TZ"]["r"] - fr["TZ"]["r"])
    print("left hand vs right: origins %.2e mm, axes %.2e deg, r %.2e mm" % (do, da, dr))
    check(do < 1e-4 and da < 1e-4 and dr < 1e-4,
          "mirrored (left-hand) subject: the same frames once ingest has mirrored it back (%.1e mm, %.1e deg)"
          % (do, da))
    flc = run_frame(dl, *COMPLETE, out="frame-complete.json")
    do = max(np.linalg.norm(np.array(flc[b]["origin"]) - np.array(fc[b]["origin"])) for b in TRUTH_KEY)
    da = max(angle_deg(np.array(flc[b]["axes"])[i], np.array(fc[b]["axes"])[i]) for b in TRUTH_KEY for i in range(3))
    check(do < 1e-4 and da < 1e-4 and abs(flc["TZ"]["r"] - fc["TZ"]["r"]) < 1e-4,
          "mirrored (left-hand) subject, completed: the same frames (%.1e mm, %.1e deg)" % (do, da))


def conventions(d):
    out = os.path.join(d, "conv.json")
    r = st.run("frame", "--help")
    check(r.returncode == 0 and "[2 mm beyond" in r.stdout and "[circle]" in r.stdout and "[0.05]" in r.stdout
          and "[quadric]" in r.stdout,
          "--help shows the options with defaults")
    for bad in ([], ["--window", "maybe", "a", "b", "c", "d", "e"], ["--terms", "cubic", "a", "b", "c", "d", "e"],
                ["--bogus"], ["--select-distance", "-1"],
                ["--complete", "both", "a", "b", "c", "d", "e"], ["--complete-tol", "0", "a", "b", "c", "d", "e"],
                ["a.ply", "b.ply"], ["--select-sphere", "1,2,3", "a", "b", "c", "d", "e"]):
        r = st.run("frame", *bad)
        check(r.returncode == 2 and r.stderr.startswith("saddle-frame: "), "usage error %s: exit 2" % bad)
    bones = [os.path.join(d, b + ".ply") for b in BONES]
    junk = os.path.join(d, "junk.ply")
    with open(junk, "w") as fp:
        fp.write("not a mesh\n")
    for what, args in (("a file that is no mesh", [junk] + bones[1:]),
                       ("an open mesh (the patch) as TZ", [os.path.join(d, "patch.ply")] + bones[1:]),
                       ("a missing file", [os.path.join(d, "none.ply")] + bones[1:])):
        if os.path.exists(out):
            os.remove(out)
        r = st.run("frame", *(args + [out]))
        check(r.returncode in (1, 3) and r.stderr.startswith("saddle-frame: ") and not os.path.exists(out),
              "%s: exit %d, no output, '%s'" % (what, r.returncode, r.stderr.strip()[:100]))
    r = st.run("frame", junk, *bones[1:], out)
    check(r.returncode == 3 and junk in r.stderr, "invalid data is exit 3 and names the file")
    a, b = os.path.join(d, "det-a.json"), os.path.join(d, "det-b.json")
    stage("frame", *bones, a)
    stage("frame", *bones, b)
    with open(a, "rb") as fa, open(b, "rb") as fb:
        check(fa.read() == fb.read(), "deterministic: the same inputs give the same bytes")
    with open(os.path.join(d, "frame-report.json")) as fp:
        rep = json.load(fp)
    check(rep["stage"] == "saddle-frame" and "select_mode" in rep["parameters"] and "tz_r" in rep["summary"],
          "--report: stage, parameters and summary")
    leftovers = [f for f in os.listdir(d) if f.startswith(".tmp-")]
    check(not leftovers, "no temporary files left behind")


def main():
    for verb in ("phantom", "ingest", "smooth", "isosurface", "correct", "laplace", "frame"):
        if not os.access(st.exe(verb), os.X_OK):
            print("SKIP: %s is not built" % st.exe(verb))
            return 77
    os.makedirs(TMP, exist_ok=True)
    first = None
    met = []
    for seed, noise in [(s, 0.0) for s in range(1, 10)] + [(s, 0.05) for s in range(1, 10)]:
        r = phantom_case(seed, noise)
        met.append(r[3])
        if first is None:
            first = r
    print("acceptance 1 (TZ origin within 0.3 mm) met on %d of %d phantom cases" % (sum(met), len(met)), flush=True)
    d, fr, truth, _ = first
    exact_surface_case(d, truth)
    small_selection(d, fr)
    conventions(d)
    synthetic_case(d, truth)
    real_case()
    if failures:
        print("%d check(s) failed:\n  %s" % (len(failures), "\n  ".join(failures)))
        return 1
    print("all checks passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
