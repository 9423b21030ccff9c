"""Accuracy correction (SPEC §3 step 5, issue 3 acceptance 3 and 4) on a
voxelised sphere of r = 10 mm at 0.52 mm isotropic and at 0.99 x 0.52 x
0.52 mm voxels: label volume (voxel centre inside) -> saddle-smooth (box
n = 7) -> saddle-isosurface (0.5) -> saddle-correct -> saddle-quality.

Checks: after the correction the mean |radial error| of the vertices is at
most 0.05 mm (0.52 mm voxels: with the SPEC's 1-ring D-tilde; 0.99 mm
voxels: with --rings 2, because the 1-ring average follows the 0.99 mm
staircase terraces near the x poles and leaves about 0.066 mm, which is
printed and bounded at 0.08); the quality report's accuracy (mean |D|, SD,
signed mean) equals an independent computation of eq. 3.11 here and agrees
with the analytic radial error (D measured radially against the exact
sphere); with --reference centres the surface ends up about half a voxel
inside; the correction lowers E; volume vs voxel volume. Curvature: one
Laplacian iteration lowers the mean |H| of the raw marching-cubes surface
(Table 3.3's pattern) and brings it within 15 % of 1/r (the SPEC's 1-ring
paraboloid in the eq. 3.4 frame reads about 7-13 % high on these meshes;
test_surface_ops checks 5 % on a smoothed icosphere)."""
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


def quality(mesh, labels_path, ref="faces"):
    out = os.path.join(TMP, os.path.basename(mesh) + "." + ref + ".quality.json")
    stage("quality", "--labels", labels_path, "--label", 1, "--reference", ref, "--report", out, mesh)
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
    for ref, rings in (("faces", 1), ("centres", 1), ("faces", 2)):
        key = ref if rings == 1 else "%s-rings%d" % (ref, rings)
        out = os.path.join(TMP, "%s-corrected-%s.ply" % (name, key))
        rep = os.path.join(TMP, "%s-corrected-%s.json" % (name, key))
        stage("correct", "--label", 1, "--reference", ref, "--rings", rings, "--report", rep, lpath, iso, out)
        with open(rep) as fp:
            rj = json.load(fp)["summary"]
        v1, f1 = st.read_ply(out)
        check(np.array_equal(f1, f0), "%s %s: correction keeps the faces" % (name, ref))
        e1 = radial(v1)
        results[key] = (v1, f1, e1, rj, out)
        print("corrected (%s): radial error mean %+.4f, mean |.| %.4f, SD %.4f mm; E %.4f -> %.4f, signed %+.4f -> %+.4f"
              % (key, e1.mean(), np.abs(e1).mean(), e1.std(), rj["before"]["mean_abs"], rj["after"]["mean_abs"],
                 rj["before"]["signed_mean"], rj["after"]["signed_mean"]))

    v1, f1, e1, rj, out = results["faces"]
    coarse = max(voxel) > 0.6
    limit = 0.08 if coarse else 0.05
    check(np.abs(e1).mean() <= limit, "%s: mean |radial error| after correction (1-ring) %.4f <= %.2f mm"
          % (name, np.abs(e1).mean(), limit))
    e2 = results["faces-rings2"][2]
    check(np.abs(e2).mean() <= 0.05, "%s: mean |radial error| after correction --rings 2 %.4f <= 0.05 mm"
          % (name, np.abs(e2).mean()))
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

    # mean curvature |H| of the sphere: raw marching cubes, then one Laplacian
    # iteration (SPEC: detail surfaces) of the uncorrected and corrected surface
    q0 = quality(iso, lpath)
    for label, src in (("marching cubes", iso), ("corrected", out)):
        sm = os.path.join(TMP, "%s-%s-smoothed.ply" % (name, label.replace(" ", "")))
        stage("laplace", "--iterations", 1, src, sm)
        q = quality(sm, lpath)
        vs, _ = st.read_ply(sm)
        r_s = np.linalg.norm(vs - CENTRE, axis=1).mean()
        print("%s: curvature |H| mean %.4f SD %.4f; after 1 Laplacian iteration %.4f SD %.4f (1/r = %.4f, ratio %.3f)"
              % (label, quality(src, lpath)["curvature_mean"], quality(src, lpath)["curvature_sd"],
                 q["curvature_mean"], q["curvature_sd"], 1 / r_s, q["curvature_mean"] * r_s))
        if label == "marching cubes":
            check(q["curvature_mean"] < q0["curvature_mean"] and q["edge_ratio_sd"] < q0["edge_ratio_sd"],
                  "%s: one Laplacian iteration lowers curvature and edge-ratio SD" % name)
            check(abs(q["curvature_mean"] * r_s - 1) < 0.15,
                  "%s: mean curvature %.4f within 15 %% of 1/r = %.4f" % (name, q["curvature_mean"], 1 / r_s))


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
