"""Accuracy correction (SPEC §3 step 5, issue 3 acceptance 3 and 4) on a
voxelised sphere of r = 10 mm at 0.52 mm isotropic and at 0.99 x 0.52 x
0.52 mm voxels: label volume (voxel centre inside) -> saddle-smooth (box
n = 7) -> saddle-isosurface (0.5) -> saddle-correct -> saddle-quality.

Checks: after the correction with saddle-correct's default neighbourhood
(a Gaussian filter of D-bar with sigma = the largest voxel edge, correct.h) the mean
|radial error| of the vertices is at most 0.05 mm on both grids, and no
larger than with the SPEC's 1-ring (--rings 1, printed: about 0.042 and
0.066 mm); the quality report's accuracy (mean |D|, SD, signed mean) equals
an independent computation of eq. 3.11 here and agrees with the analytic
radial error (D measured radially against the exact sphere); with
--reference centres the surface ends up about half a voxel inside; the
correction lowers E; volume vs voxel volume. Curvature (acceptance 4):
after 3 Laplacian iterations (the reference surfaces' chain) the mean |H|
of saddle-quality's default (edge) estimator is within 5 % of 1/r and
equals an independent computation here; 1 and 3 iterations lower the
edge-ratio SD of the corrected surface; the figures of the SPEC paraboloid
are printed."""
import json
import os
import sys

import nibabel
import numpy as np

import surface_tools as st

TMP = os.path.join(os.environ.get("SADDLE_TMP", "/tmp"), "test_correction")
os.makedirs(TMP, exist_ok=True)
R = 10.0
CENTRE = np.array([3.1, -2.3, 40.7])       # mm, off the voxel grid

failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        failures.append(what)


def stage(verb, *args):
    p = st.run(verb, *args)
    if p.returncode != 0:
        print("saddle-%s %s\n%s" % (verb, " ".join(map(str, args)), p.stderr))
        raise SystemExit("saddle-%s failed with exit %d" % (verb, p.returncode))
    return p


def sphere_labels(voxel):
    """Label 1 where the voxel centre is inside the sphere; the grid leaves a
    margin of the box filter's half width plus 3 voxels."""
    voxel = np.asarray(voxel, float)
    half = np.ceil((R + 3 * voxel + 3 * voxel) / voxel).astype(int) + 1
    dim = 2 * half + 1
    # origin so the sphere centre sits at a generic fraction of a voxel
    frac = np.array([0.31, 0.57, 0.12])
    origin = CENTRE - (half + frac) * voxel
    aff = np.diag(list(voxel) + [1.0])
    aff[:3, 3] = origin
    ii, jj, kk = np.meshgrid(*[np.arange(n) for n in dim], indexing="ij")
    x = origin[0] + ii * voxel[0] - CENTRE[0]
    y = origin[1] + jj * voxel[1] - CENTRE[1]
    z = origin[2] + kk * voxel[2] - CENTRE[2]
    lab = ((x * x + y * y + z * z) <= R * R).astype(np.uint8)
    return lab, aff


def surface(labels_path, name):
    """Box filter n = 7 and marching cubes at 0.5 with our stages."""
    smooth = os.path.join(TMP, name + "-smooth.nii.gz")
    iso = os.path.join(TMP, name + "-iso.ply")
    stage("smooth", "--label", 1, "--box", 7, labels_path, smooth)
    stage("isosurface", "--level", 0.5, smooth, iso)
    return iso


def radial(v):
    return np.linalg.norm(v - CENTRE, axis=1) - R


def quality(mesh, labels_path, ref="faces", curvature="edge"):
    out = os.path.join(TMP, os.path.basename(mesh) + "." + ref + "." + curvature + ".quality.json")
    stage("quality", "--labels", labels_path, "--label", 1, "--reference", ref, "--curvature", curvature, "--report",
          out, mesh)
    with open(out) as fp:
        return json.load(fp)["summary"]


def nearest_lowest(v, pts):
    """Nearest vertex with ties going to the lowest index, as the C grid does."""
    from scipy.spatial import cKDTree
    d, idx = cKDTree(v).query(pts, k=4)
    best = idx[:, 0].copy()
    for k in range(1, 4):
        tie = (np.abs(d[:, k] - d[:, 0]) <= 1e-9) & (idx[:, k] < best)
        best[tie] = idx[tie, k]
    return best


def one_case(voxel, name):
    print("--- %s: voxels %s mm" % (name, voxel))
    lab, aff = sphere_labels(voxel)
    img = nibabel.Nifti1Image(lab, aff)
    img.set_sform(aff, code=2)
    img.set_qform(aff, code=2)
    lpath = os.path.join(TMP, name + "-labels.nii.gz")
    nibabel.save(img, lpath)
    aff = nibabel.load(lpath).affine      # as stored (float32 sform), as the stages read it
    iso = surface(lpath, name)
    v0, f0 = st.read_ply(iso)
    e0 = radial(v0)
    print("marching cubes: %d vertices, radial error mean %+.4f, mean |.| %.4f mm" % (len(v0), e0.mean(),
                                                                                     np.abs(e0).mean()))
    results = {}
    for ref, opt in (("faces", ()), ("centres", ()), ("faces", ("--rings", 1))):
        key = ref if not opt else "%s-rings1" % ref
        out = os.path.join(TMP, "%s-corrected-%s.ply" % (name, key))
        rep = os.path.join(TMP, "%s-corrected-%s.json" % (name, key))
        stage("correct", "--label", 1, "--reference", ref, *opt, "--report", rep, lpath, iso, out)
        with open(rep) as fp:
            rj = json.load(fp)
        v1, f1 = st.read_ply(out)
        check(np.array_equal(f1, f0), "%s %s: correction keeps the faces" % (name, key))
        e1 = radial(v1)
        results[key] = (v1, f1, e1, rj["summary"], out)
        par = rj["parameters"]
        print("corrected (%s; %s): radial error mean %+.4f, mean |.| %.4f, SD %.4f mm; E %.4f -> %.4f, signed %+.4f -> "
              "%+.4f; %.1f neighbours" % (key, "Gaussian sigma %.3f mm" % par["sigma"] if par["neighbourhood"] == "gaussian"
                                         else "rings %d" % par["rings"], e1.mean(), np.abs(e1).mean(), e1.std(),
                                         rj["summary"]["before"]["mean_abs"], rj["summary"]["after"]["mean_abs"],
                                         rj["summary"]["before"]["signed_mean"], rj["summary"]["after"]["signed_mean"],
                                         rj["summary"]["neighbours_mean"]))

    v1, f1, e1, rj, out = results["faces"]
    check(np.abs(e1).mean() <= 0.05, "%s: mean |radial error| after correction (default) %.4f <= 0.05 mm"
          % (name, np.abs(e1).mean()))
    e_spec = results["faces-rings1"][2]
    check(np.abs(e1).mean() <= np.abs(e_spec).mean(),
          "%s: the default neighbourhood is no worse than the SPEC 1-ring (%.4f vs %.4f mm)"
          % (name, np.abs(e1).mean(), np.abs(e_spec).mean()))
    check(np.abs(e1).mean() < np.abs(e0).mean(), "%s: the correction lowers the radial error" % name)
    check(rj["after"]["mean_abs"] < rj["before"]["mean_abs"], "%s: the correction lowers E" % name)

    # the quality report's accuracy: same numbers as eq. 3.11 computed here
    for label, (v, f) in (("uncorrected", (v0, f0)), ("corrected", (v1, f1))):
        path = iso if label == "uncorrected" else out
        q = quality(path, lpath)
        pts = st.boundary_points(lab, 1, aff, "faces")
        near = nearest_lowest(v, pts)
        D = np.einsum("ij,ij->i", v[near] - pts, st.vertex_normals(v, f)[near])
        check(q["accuracy_points"] == len(pts), "%s %s: %d boundary points" % (name, label, len(pts)))
        # (vertices equidistant from a point up to rounding, which the lattice
        # makes common, may go either way: a few in thousands, so 5e-5 mm)
        check(abs(q["accuracy_mean"] - np.abs(D).mean()) < 5e-5 and
              abs(q["accuracy_sd"] - np.abs(D).std(ddof=1)) < 5e-5 and
              abs(q["accuracy_signed_mean"] - D.mean()) < 5e-5,
              "%s %s: report E %.6f SD %.6f signed %+.6f = eq. 3.11 here (%.6f %.6f %+.6f)"
              % (name, label, q["accuracy_mean"], q["accuracy_sd"], q["accuracy_signed_mean"], np.abs(D).mean(),
                 np.abs(D).std(ddof=1), D.mean()))
        # analytic: D measured radially against the exact sphere, i.e. the radial
        # error of the nearest vertex minus the voxel boundary's own offset
        Drad = np.linalg.norm(v[near] - CENTRE, axis=1) - np.linalg.norm(pts - CENTRE, axis=1)
        check(abs(q["accuracy_mean"] - np.abs(Drad).mean()) < 0.01 and abs(q["accuracy_signed_mean"] - Drad.mean()) < 0.01,
              "%s %s: E %.4f, signed %+.4f agree with the analytic radial error (%.4f, %+.4f) to 0.01 mm"
              % (name, label, q["accuracy_mean"], q["accuracy_signed_mean"], np.abs(Drad).mean(), Drad.mean()))
        # the signed accuracy is the mean radial error of the surface (the voxel
        # faces are unbiased)
        check(abs(q["accuracy_signed_mean"] - radial(v).mean()) < 0.02,
              "%s %s: signed accuracy %+.4f = mean radial error of the vertices %+.4f (0.02 mm)"
              % (name, label, q["accuracy_signed_mean"], radial(v).mean()))
        check(q["closed"] and q["manifold"] and q["genus"] == 0, "%s %s: closed genus-0 manifold" % (name, label))
        vox_true = 4 / 3 * np.pi * R ** 3
        check(abs(q["voxel_volume"] - lab.sum() * np.prod(voxel)) < 1e-6 * q["voxel_volume"] and
              abs(q["voxel_volume"] / vox_true - 1) < 0.01,
              "%s %s: voxel volume %.1f mm^3 (sphere %.1f)" % (name, label, q["voxel_volume"], vox_true))
        if label == "corrected":
            check(abs(q["volume"] / q["voxel_volume"] - 1) < 0.01,
                  "%s: corrected surface encloses the voxel volume (ratio %.4f)" % (name, q["volume"] / q["voxel_volume"]))

    # --reference centres: the thesis's half voxel inside
    vc, fc, ec, rc, outc = results["centres"]
    shift = (e1 - ec).mean()
    vmin, vmax = min(voxel), max(voxel)
    check(0.3 * vmin <= shift <= 0.55 * vmax,
          "%s: --reference centres sits %.3f mm inside the faces result (half voxel %.3f..%.3f)"
          % (name, shift, vmin / 2, vmax / 2))
    check(ec.mean() < -0.3 * vmin, "%s: --reference centres: mean radial error %+.3f mm < 0" % (name, ec.mean()))

    # mean curvature |H| (acceptance 4): the corrected surface, then 1 and 3
    # Laplacian iterations (SPEC: detail / reference surfaces)
    q = {"corrected": quality(out, lpath)}
    for it in (1, 3):
        sm = os.path.join(TMP, "%s-smoothed%d.ply" % (name, it))
        stage("laplace", "--iterations", it, out, sm)
        q["%dx" % it] = quality(sm, lpath)
    vs, fs = st.read_ply(sm)
    r_s = np.linalg.norm(vs - CENTRE, axis=1).mean()
    spec = quality(sm, lpath, curvature="spec")
    for k in ("corrected", "1x", "3x"):
        print("%s %-9s: curvature |H| mean %.4f SD %.4f, edge ratio SD %.3f" % (name, k, q[k]["curvature_mean"],
                                                                             q[k]["curvature_sd"], q[k]["edge_ratio_sd"]))
    # (the mean curvature's fall, Table 3.3, is checked on the phantom in
    # test_surface_phantom: this box-7 sphere is smooth at the vertex scale
    # before any iteration, |H| r = 1.00-1.02, and the umbrella operator's
    # valence bumps add a little, which the edge estimator shows)
    check(q["corrected"]["edge_ratio_sd"] > q["1x"]["edge_ratio_sd"] > q["3x"]["edge_ratio_sd"],
          "%s: 1 and 3 Laplacian iterations lower the edge-ratio SD" % name)
    H, A = st.edge_mean_curvature(vs, fs)
    mine = float((np.abs(H) * A).sum() / A.sum())
    check(q["3x"]["curvature_estimator"] == "edge" and abs(q["3x"]["curvature_mean"] - mine) < 1e-9,
          "%s: report's mean |H| %.6f = the edge estimate here %.6f (signed %.4f)"
          % (name, q["3x"]["curvature_mean"], mine, float((H * A).sum() / A.sum())))
    check(abs(q["3x"]["curvature_mean"] * r_s - 1) < 0.05,
          "%s: after 3 iterations mean curvature %.4f within 5 %% of 1/r = %.4f (ratio %.3f; SPEC paraboloid %.3f)"
          % (name, q["3x"]["curvature_mean"], 1 / r_s, q["3x"]["curvature_mean"] * r_s, spec["curvature_mean"] * r_s))


def main():
    for verb in ("smooth", "isosurface", "correct", "quality", "laplace"):
        if not os.access(st.exe(verb), os.X_OK):
            print("SKIP: %s is not built" % st.exe(verb))
            return 77
    one_case((0.52, 0.52, 0.52), "iso052")
    one_case((0.99, 0.52, 0.52), "aniso099")
    if failures:
        print("%d failure(s)" % len(failures))
        return 1
    print("all passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
