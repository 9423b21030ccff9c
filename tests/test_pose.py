"""saddle-pose (SPEC §4, issue 4 acceptance 2, 3 and 5): the detail ->
reference pose of TZ and MC1 by pose clustering, ICP and repeated runs.

Error of a pose against the truth: the rotation angle between them (eq.
3.40) and the distance between the images of the detail surface's centroid
(the translation of a 4x4 depends on where the scanner's origin lies, so
|t - t_true| is not a fair measure for a bone 300 mm from it).

- Phantom (saddle-phantom seeds 1..9, with and without 5 % boundary noise),
  surfaces by the pipeline's own rules (pipeline/Makefile), the pose refined
  against the detail labels (--labels, as the pipeline runs it): both bones
  within 0.2 deg and 0.05 mm of truth.json's pose on every case (acceptance
  2; see ACCEPT below), the median MC1 error <= 0.13 deg and at most half of
  ICP's alone; per-run SD <= 0.2 deg and 0.05 mm; TZ with MC1's pose as --prior (the phantom TZ is exactly
  symmetric under a half turn about its y axis: without the prior this is
  reported as ambiguous, checked once). The search must find the surfaces'
  best fit: its ICP pose (label_refinement.icp_matrix) within 0.05 deg /
  0.01 mm of the ICP optimum started from the truth (--start). That optimum
  is itself up to 1.3 deg from the truth on the cut detail MC1 (its twist
  about the long axis has a lever of about 1 mm, and the detail surface's
  voxel-scale errors decide it); the labels bring it within 0.2 deg. The
  figures without the refinement are printed beside.
- n = 100 runs with the defaults once (phantom seed 1, MC1), timed.
- Real bones (../shared/data/opensim-hand voxelised by scripts/real-subject)
  and the same subject mirrored (both images x -> -x with nibabel, processed
  as they are), refined against the labels: within 0.5 deg and 0.2 mm of the
  (mirrored) truth.
- Robustness: a voxelised ellipsoid of revolution and a surface with too few
  points give ambiguous: true with a reason.
- Command line: --help, usage errors (2), invalid input (3, no output; also
  a missing or non-label --labels volume), determinism, the report.
"""
import json
import os
import shutil
import subprocess
import sys
import time

import numpy as np

import surface_tools as st

SRC = os.environ.get("SADDLE_SOURCE", ".")
SHARED = os.environ.get("SADDLE_SHARED", os.path.join(SRC, "..", "shared"))
TMP = os.path.join(os.environ.get("SADDLE_TMP", "/tmp"), "test_pose")
failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what, flush=True)
    if not cond:
        failures.append(what)


def run(verb, *args, expect=0):
    r = st.run(verb, *args)
    if expect is not None and r.returncode != expect:
        print("saddle-%s %s\n%s" % (verb, " ".join(map(str, args)), r.stderr))
        raise SystemExit("saddle-%s exited %d, expected %d" % (verb, r.returncode, expect))
    return r


def load(path):
    with open(path) as fp:
        return json.load(fp)


def angdist(r1, r2):
    c = (np.trace(np.asarray(r1).T @ np.asarray(r2)) - 1) / 2
    return np.degrees(np.arccos(np.clip(c, -1, 1)))


def pose_error(o, truth):
    """(degrees, mm at the detail centroid) of output o against a 4x4."""
    P = np.asarray(truth)
    R, t, c = np.asarray(o["R"]), np.asarray(o["t"]), np.asarray(o["centroid"])
    return angdist(R, P[:3, :3]), float(np.linalg.norm(R @ c + t - (P[:3, :3] @ c + P[:3, 3])))


def make_surfaces(subjects, out, ids):
    """Bone surfaces (TZ, MC1) of both images by the pipeline's Makefile."""
    targets = [os.path.join(out, i, "surfaces", img, b + ".ply")
               for i in ids for img in ("reference", "detail") for b in ("tz", "mc1")]
    r = subprocess.run(["make", "--no-print-directory", "-j2", "-f", "pipeline/Makefile", "BIN=" + st.BIN,
                        "SUBJECTS=" + subjects, "OUT=" + out] + targets,
                       cwd=SRC, capture_output=True, text=True)
    if r.returncode:
        print(r.stdout[-3000:], r.stderr[-3000:])
        raise SystemExit("make failed")


def surf(out, i, img, b):
    """The surface the pipeline's pose stage reads: the detail's final one,
    the reference's accuracy-corrected one (pipeline/Makefile)."""
    return os.path.join(out, i, "surfaces", img, b + ("-corrected" if img == "reference" else "") + ".ply")


LABEL = {"tz": 1, "mc1": 2}     # saddle-ingest's labels


def labels(out, i, b):
    """The pipeline's refinement options: the ingested detail labels."""
    return ["--labels", os.path.join(out, i, "volumes", "detail.nii.gz"), "--label", str(LABEL[b])]


def estimate(out, i, b, dest, *extra):
    run("pose", *extra, surf(out, i, "detail", b), surf(out, i, "reference", b), dest)
    return load(dest)


def optimum(out, i, b, truth, dest):
    """The ICP optimum of the given surfaces, started from the truth."""
    start = dest + ".start.json"
    with open(start, "w") as fp:
        json.dump({"matrix": np.asarray(truth).tolist()}, fp)
    return estimate(out, i, b, dest, "--runs", "1", "--start", start)


def icp_only(o):
    """The output as it was before the label refinement."""
    lf = o.get("label_refinement")
    if lf is None:
        return o
    M = np.asarray(lf["icp_matrix"])
    return dict(o, R=M[:3, :3].tolist(), t=M[:3, 3].tolist())


def bone_checks(name, o, truth, tol_deg, tol_mm, opt=None, acceptance=None):
    """Checks of one estimate; acceptance (deg, mm), if given and not the
    tolerance, is printed as met or not."""
    deg, mm = pose_error(o, truth)
    d = o["diagnostics"]
    lf = o.get("label_refinement")
    if lf is not None:
        check(lf["applied"] and lf["converged"], "%s: refined against the labels (%s)" % (name, lf["note"]))
    fig = ("%s: %.3f deg, %.4f mm from the truth%s; per-run SD %.4f deg %.4f mm over %d runs (clustering alone: "
           "RMS %.2f deg %.3f mm); ICP rms %.3f mm, overlap %.3f" % (
               name, deg, mm, " (ICP alone %.3f deg, %.4f mm; %d of %d boundary voxels on the wrong side, %d "
               "outliers)" % (pose_error(icp_only(o), truth) + (lf["wrong_side_voxels"], lf["used_voxels"],
                                                                lf["outlier_voxels"])) if lf else "",
               o["sd_deg"], o["sd_mm"], o["runs"], d["cluster_rms_deg"] or 0, d["cluster_rms_mm"] or 0,
               o["icp_rms_mm"], o["overlap"]))
    check(not o["ambiguous"], "%s: not ambiguous (%s)" % (name, o["why"]))
    check(o["sd_deg"] <= 0.2 and o["sd_mm"] <= 0.05, name + ": per-run SD <= 0.2 deg, 0.05 mm")
    if opt is not None:
        od, om = pose_error(icp_only(o), np.asarray(opt["matrix"]))
        check(od <= 0.05 and om <= 0.01, "%s: the search's ICP pose at the surfaces' best fit (ICP from the truth) "
              "to %.4f deg, %.4f mm" % (name, od, om))
    check(deg <= tol_deg and mm <= tol_mm, "%s: within %g deg, %g mm" % (fig, tol_deg, tol_mm))
    if acceptance and acceptance != (tol_deg, tol_mm):
        print("%s: acceptance 2 (%g deg, %g mm): %s" % (name, acceptance[0], acceptance[1],
              "met" if deg <= acceptance[0] and mm <= acceptance[1] else "NOT met"), flush=True)
    return deg, mm


# Acceptance 2 on the phantom, both bones, every case. Measured on seeds
# 1-9: TZ 0.03-0.13 deg, MC1 (cut by the detail image's field of view)
# 0.04-0.18 deg, ICP alone up to 1.34 deg. The refinement's last scale and
# outlier cut (fit/pose_labels.h) were chosen on seeds 1-6; seeds 7-9 check
# them on cases they were not chosen on.
ACCEPT = (0.2, 0.05)
SEEDS = (1, 2, 3, 4, 5, 6, 7, 8, 9)


def phantom_cases():
    subjects, out = os.path.join(TMP, "subjects"), os.path.join(TMP, "out")
    ids = []
    for seed in SEEDS:
        for noise in (0.0, 0.05):
            i = "ph%d%s" % (seed, "n" if noise else "")
            ids.append(i)
            if not os.path.exists(os.path.join(subjects, i, "truth.json")):
                run("phantom", "--seed", seed, "--noise", noise, os.path.join(subjects, i))
    t0 = time.time()
    make_surfaces(subjects, out, ids)
    print("phantom surfaces: %.1f s" % (time.time() - t0), flush=True)
    res = os.path.join(TMP, "res")
    os.makedirs(res, exist_ok=True)
    figures = []
    for i in ids:
        truth = load(os.path.join(subjects, i, "truth.json"))
        mc1 = estimate(out, i, "mc1", os.path.join(res, i + "-mc1.json"), "--runs", "5", "--seed", "3",
                       *labels(out, i, "mc1"))
        tz = estimate(out, i, "tz", os.path.join(res, i + "-tz.json"), "--runs", "5", "--seed", "3",
                      "--prior", os.path.join(res, i + "-mc1.json"), *labels(out, i, "tz"))
        for b, o in (("mc1", mc1), ("tz", tz)):
            opt = optimum(out, i, b, truth["pose_" + b], os.path.join(res, i + "-" + b + "-opt.json"))
            figures.append((i, b) + bone_checks("phantom %s %s" % (i, b.upper()), o, truth["pose_" + b], *ACCEPT, opt,
                                                acceptance=ACCEPT) + pose_error(icp_only(o), truth["pose_" + b]))
    met = sum(f[2] <= ACCEPT[0] and f[3] <= ACCEPT[1] for f in figures)
    print("acceptance 2 (%g deg, %g mm) on the phantom: met in %d of %d bone cases" % (ACCEPT + (met, len(figures))))
    mc1 = [f for f in figures if f[1] == "mc1"]
    med, icp_mean, mean = (float(np.median([f[2] for f in mc1])), float(np.mean([f[4] for f in mc1])),
                           float(np.mean([f[2] for f in mc1])))
    check(med <= 0.13 and icp_mean >= 2 * mean,
          "phantom MC1 over %d cases: median %.3f deg <= 0.13 with the labels; mean %.3f deg, ICP alone %.3f deg "
          "(at least twice)" % (len(mc1), med, mean, icp_mean))
    # the exactly symmetric phantom TZ without a prior: flagged, not silently wrong
    o = estimate(out, "ph1", "tz", os.path.join(res, "ph1-tz-noprior.json"), "--runs", "3")
    check(o["ambiguous"] and "second pose" in o["why"] and abs(o["diagnostics"]["tie_angle_deg"] - 180) < 5,
          "phantom TZ without --prior: ambiguous, a second pose 180 deg away (%s)" % o["why"])
    # n = 100 with the defaults, once
    t0 = time.time()
    o = estimate(out, "ph1", "mc1", os.path.join(res, "ph1-mc1-100.json"), *labels(out, "ph1", "mc1"))
    sec = time.time() - t0
    check(o["runs"] == 100 and o["samples"] == 100000, "defaults: 100 runs of 10^5 samples")
    deg, mm = bone_checks("phantom ph1 MC1, n = 100 (%.1f s, sem %.2g deg %.2g mm)" % (sec, o["sem_deg"], o["sem_mm"]),
                          o, load(os.path.join(subjects, "ph1", "truth.json"))["pose_mc1"], *ACCEPT,
                          load(os.path.join(res, "ph1-mc1-opt.json")))
    print("phantom figures (deg, mm; ICP alone): " + ", ".join("%s %s %.3f %.4f (%.3f %.4f)" % f for f in figures),
          flush=True)


def mirror_subject(src, dst):
    import nibabel as nib
    os.makedirs(dst, exist_ok=True)
    M = np.diag([-1.0, 1, 1, 1])
    for n in ("reference", "detail"):
        img = nib.load(os.path.join(src, n + ".nii.gz"))
        A = M @ img.affine
        out = nib.Nifti1Image(np.asarray(img.dataobj), A, img.header)
        out.set_sform(A, code=int(img.header["sform_code"]) or 2)
        out.set_qform(A, code=int(img.header["qform_code"]) or 2)
        nib.save(out, os.path.join(dst, n + ".nii.gz"))
    t = load(os.path.join(src, "truth.json"))
    with open(os.path.join(dst, "truth.json"), "w") as fp:
        json.dump({k: (M @ np.asarray(t[k]) @ M).tolist() for k in ("pose_tz", "pose_mc1")}, fp)


def real_cases():
    meshes = os.path.join(SHARED, "data", "opensim-hand")
    if not os.path.isdir(meshes):
        print("skip real bones: %s is absent" % meshes)
        return
    subjects, out = os.path.join(TMP, "real-subjects"), os.path.join(TMP, "real-out")
    if not os.path.exists(os.path.join(subjects, "osh", "truth.json")):
        subprocess.run([os.path.join(SRC, "scripts", "real-subject"), st.BIN, meshes, os.path.join(subjects, "osh")],
                       check=True, stdout=subprocess.DEVNULL)
    mirror_subject(os.path.join(subjects, "osh"), os.path.join(subjects, "oshleft"))
    make_surfaces(subjects, out, ["osh", "oshleft"])
    res = os.path.join(TMP, "res")
    for i, what in (("osh", "real bones"), ("oshleft", "real bones mirrored (a left hand)")):
        truth = load(os.path.join(subjects, i, "truth.json"))
        mc1 = estimate(out, i, "mc1", os.path.join(res, i + "-mc1.json"), "--runs", "5", *labels(out, i, "mc1"))
        tz = estimate(out, i, "tz", os.path.join(res, i + "-tz.json"), "--runs", "5", "--prior",
                      os.path.join(res, i + "-mc1.json"), *labels(out, i, "tz"))
        for b, o in (("mc1", mc1), ("tz", tz)):
            bone_checks("%s %s" % (what, b.upper()), o, truth["pose_" + b], 0.5, 0.2)


def ellipsoid_surface(path, axes, R, c, vox, Rgrid, box, laplace, sub=3):
    """A voxelised ellipsoid (label 1) through the surface stages."""
    import nibabel as nib
    fov = 2.4 * max(axes)
    n = np.ceil(fov / np.asarray(vox)).astype(int)
    A = np.eye(4)
    A[:3, :3] = Rgrid @ np.diag(vox)
    A[:3, 3] = c - A[:3, :3] @ (n / 2)
    ii = np.stack(np.meshgrid(*[np.arange(k) for k in n], indexing="ij"), -1).reshape(-1, 3).astype(float)
    cnt = np.zeros(len(ii))
    offs = (np.arange(sub) + 0.5) / sub - 0.5
    for ox in offs:
        for oy in offs:
            for oz in offs:
                y = ((ii + [ox, oy, oz]) @ A[:3, :3].T + A[:3, 3] - c) @ R
                cnt += ((y / axes) ** 2).sum(1) <= 1
    vol = path[:-4] + ".nii.gz"
    nib.save(nib.Nifti1Image((cnt >= sub ** 3 / 2).astype(np.uint8).reshape(n), A), vol)
    base = path[:-4]
    run("smooth", "--label", 1, "--box", box, vol, base + "-s.nii.gz")
    run("isosurface", "--level", 0.5, base + "-s.nii.gz", base + "-raw.ply")
    run("correct", "--label", 1, vol, base + "-raw.ply", base + "-c.ply")
    run("laplace", "--iterations", laplace, base + "-c.ply", path)


def rot(axis, deg):
    a = np.radians(deg)
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


def robustness_cases():
    d = os.path.join(TMP, "robust")
    os.makedirs(d, exist_ok=True)
    axes = np.array([7.0, 7.0, 13.0])      # of revolution about the third axis
    R0 = rot([1, 2, 3], 35)
    M = rot([0.3, -0.5, 1], 12)
    ellipsoid_surface(os.path.join(d, "ell-ref.ply"), axes, R0, np.array([10.0, -5, 3]), [0.34, 0.38, 0.34],
                      rot([0, 0, 1], 10), 7, 3)
    ellipsoid_surface(os.path.join(d, "ell-det.ply"), axes, M @ R0, np.array([12.0, -6, 4.5]), [0.99, 0.52, 0.52],
                      rot([0, 1, 0], -15), 3, 1)
    out = os.path.join(d, "ell.json")
    run("pose", "--runs", 5, os.path.join(d, "ell-det.ply"), os.path.join(d, "ell-ref.ply"), out)
    o = load(out)
    check(o["ambiguous"] and o["why"], "ellipsoid of revolution: ambiguous (%s)" % o["why"])
    check("constrains" in (o["why"] or ""), "ellipsoid of revolution: the unconstrained rotation is named "
          "(information ratio %.2g)" % o["diagnostics"]["information_ratio"])
    # too few points: a 42-vertex ball against the phantom's TZ
    v, f = st.icosphere(1, r=4.0, centre=(3, 2, 1))
    st.write_ply(os.path.join(d, "tiny.ply"), v, f)
    ref = surf(os.path.join(TMP, "out"), "ph1", "reference", "tz")
    out = os.path.join(d, "tiny.json")
    run("pose", "--runs", 3, os.path.join(d, "tiny.ply"), ref, out)
    o = load(out)
    check(o["ambiguous"] and "too few points" in (o["why"] or ""), "too few points: ambiguous (%s)" % o["why"])
    check(np.allclose(np.asarray(o["matrix"])[3], [0, 0, 0, 1]) and np.allclose(o["R"], np.eye(3)),
          "too few points: the pose is only the centroid translation")


def cli_cases():
    d = os.path.join(TMP, "cli")
    os.makedirs(d, exist_ok=True)
    r = run("pose", "--help")
    check("[100000]" in r.stdout and "[100]" in r.stdout and "[1]" in r.stdout, "--help shows the defaults")
    det, ref = surf(os.path.join(TMP, "out"), "ph1", "detail", "mc1"), surf(os.path.join(TMP, "out"), "ph1",
                                                                           "reference", "mc1")
    out = os.path.join(d, "out.json")
    for args in ([], [det, ref], ["--bogus", det, ref, out], ["--samples", "0", det, ref, out],
                 ["--runs", "x", det, ref, out], ["--sides", "5,2", det, ref, out]):
        r = run("pose", *args, expect=None)
        check(r.returncode == 2 and r.stderr.startswith("saddle-pose: "), "usage error %s -> exit 2" % args[:2])
    bad = os.path.join(d, "bad.ply")
    with open(bad, "w") as fp:
        fp.write("ply\nformat ascii 1.0\nelement vertex 2\nend_header\n1 2\n")
    lab = os.path.join(TMP, "out", "ph1", "volumes", "detail.nii.gz")
    smooth = os.path.join(TMP, "out", "ph1", "surfaces", "detail", "mc1-smooth.nii.gz")
    r = run("pose", "--labels", lab, det, ref, out, expect=None)
    check(r.returncode == 2 and "--label" in r.stderr, "--labels without --label -> exit 2 (%s)" % r.stderr.strip())
    for args in ([os.path.join(d, "missing.ply"), ref, out], [bad, ref, out],
                 ["--labels", os.path.join(d, "missing.nii.gz"), "--label", "2", det, ref, out],
                 ["--labels", smooth, "--label", "2", det, ref, out],
                 ["--labels", lab, "--label", "7", det, ref, out]):
        if os.path.exists(out):
            os.remove(out)
        r = run("pose", *args, expect=None)
        check(r.returncode == 3 and not os.path.exists(out) and "saddle-pose: " in r.stderr,
              "invalid input %s -> exit 3, no output (%s)" % (" ".join(os.path.basename(a) for a in args[:-3]) or
                                                               os.path.basename(args[0]), r.stderr.strip()))
    # the labels of another bone (TZ's for MC1's surfaces): too few of its boundary voxels lie
    # near MC1, so the refinement is not applied, says why (also as a warning), and the pose is ICP's
    wrong = os.path.join(d, "wrong-label.json")
    run("pose", "--runs", 2, "--samples", 20000, "--labels", lab, "--label", 1, det, ref, wrong)
    o = load(wrong)
    lf = o["label_refinement"]
    check(not lf["applied"] and "not applied" in (lf["note"] or "") and
          np.allclose(np.asarray(o["matrix"]), np.asarray(lf["icp_matrix"]), atol=0),
          "labels of another bone: not applied, the ICP pose kept (%s)" % lf["note"])
    check(o["ambiguous"] and "detail labels was not applied" in (o["why"] or ""),
          "labels of another bone: a warning (ambiguous: %s)" % o["why"])
    a, b, rep = os.path.join(d, "a.json"), os.path.join(d, "b.json"), os.path.join(d, "report.json")
    run("pose", "--runs", 2, "--samples", 20000, "--seed", 7, det, ref, a)
    run("pose", "--runs", 2, "--samples", 20000, "--seed", 7, "--report", rep, det, ref, b)
    c2 = os.path.join(d, "c.json")
    run("pose", "--runs", 3, "--samples", 20000, "--seed", 7, "--threads", 2, det, ref, c2)
    run("pose", "--runs", 3, "--samples", 20000, "--seed", 7, "--threads", 1, det, ref, a + ".3")
    with open(a, "rb") as fa, open(b, "rb") as fb:
        check(fa.read() == fb.read(), "same seed: identical output")
    with open(a + ".3", "rb") as fa, open(c2, "rb") as fb:
        check(fa.read() == fb.read(), "--threads 2: the same output as one thread")
    rp = load(rep)
    check(rp["stage"] == "saddle-pose" and rp["parameters"]["seed"] == 7 and "seconds" in rp["summary"],
          "report: stage, parameters, summary")
    o = load(a)
    for k in ("R", "t", "matrix", "euler_deg", "sd_deg", "sd_mm", "sem_deg", "sem_mm", "runs", "seed", "samples",
              "icp_rms_mm", "overlap", "ambiguous", "why"):
        check(k in o, "output has " + k)
    M = np.asarray(o["matrix"])
    check(np.allclose(M[:3, :3], o["R"]) and np.allclose(M[:3, 3], o["t"]), "matrix = [R t]")


def main():
    for verb in ("pose", "phantom", "smooth", "isosurface", "correct", "laplace", "ingest", "voxelize"):
        if not os.path.exists(st.exe(verb)):
            print("skip: %s is not built" % st.exe(verb))
            return 77
    os.makedirs(TMP, exist_ok=True)
    t0 = time.time()
    phantom_cases()
    real_cases()
    robustness_cases()
    cli_cases()
    print("test_pose: %.0f s, %d failure(s)" % (time.time() - t0, len(failures)))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
