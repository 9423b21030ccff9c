"""saddle-phantom (SPEC §10): determinism, volumes, connectivity, truth
transforms, poses, mirroring, the TZ saddle's radius, perturbations and the
command line. Runs the stage in $SADDLE_TMP/phantom/."""
import json
import os
import shutil
import subprocess
import sys

import nibabel as nib
import numpy as np
import scipy.ndimage as ndi

BIN = os.environ.get("SADDLE_BIN", "")
TMP = os.path.join(os.environ.get("SADDLE_TMP", "/tmp"), "phantom")
EXE = os.path.join(BIN, "saddle-phantom")
FILES = ("reference.nii.gz", "detail.nii.gz", "truth.json")
LABELS = {"TZ": 1, "MC1": 2, "MC2": 3, "MC3": 4}

failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        failures.append(what)


def run(name, *args):
    out = os.path.join(TMP, name)
    shutil.rmtree(out, ignore_errors=True)
    subprocess.run([EXE, *args, out], check=True)
    return out


def load(out, f):
    img = nib.load(os.path.join(out, f))
    return np.asarray(img.dataobj).astype(np.int32), img.affine


def truth(out):
    with open(os.path.join(out, "truth.json")) as fh:
        return json.load(fh)


def mat(t, key):
    return np.array(t[key], dtype=float)


def centres(affine, ijk):
    return ijk @ affine[:3, :3].T + affine[:3, 3]


def voxel_volume(affine):
    return abs(np.linalg.det(affine[:3, :3]))


def main():
    if not os.access(EXE, os.X_OK):
        print("saddle-phantom not built: " + EXE)
        return 77
    os.makedirs(TMP, exist_ok=True)

    # --- determinism
    a = run("seed1a")
    b = run("seed1b", "--seed", "1")
    c = run("seed2", "--seed", "2")
    for f in FILES:
        ba, bb, bc = (open(os.path.join(d, f), "rb").read() for d in (a, b, c))
        check(ba == bb, f"same seed -> identical {f}")
        check(ba != bc, f"different seed -> different {f}")
    check(not any(n.startswith(".tmp") for n in os.listdir(a)), "no temporary files left")

    for out in (a, c):
        t = truth(out)
        tag = f"seed {t['seed']}"
        ref, aref = load(out, "reference.nii.gz")
        det, adet = load(out, "detail.nii.gz")
        check(np.allclose(aref, mat(t["reference_image"], "affine"), atol=1e-6), f"{tag}: reference affine in truth")
        check(np.allclose(adet, mat(t["detail_image"], "affine"), atol=1e-6), f"{tag}: detail affine in truth")
        check(abs(np.linalg.det(aref[:3, :3]) - 0.34 * 0.38 * 0.34) < 1e-6, f"{tag}: reference voxel size")
        check(abs(np.linalg.det(adet[:3, :3]) - 0.99 * 0.52 * 0.52) < 1e-6, f"{tag}: detail voxel size")

        # --- voxel volumes vs analytic volumes (1 %), one component per bone
        for img, aff, key, bones in ((ref, aref, "reference", LABELS), (det, adet, "detail", ("TZ", "MC1"))):
            vv = voxel_volume(aff)
            check(set(np.unique(img)) == {0} | {LABELS[n] for n in bones}, f"{tag}: {key} labels")
            for name in bones:
                lab = LABELS[name]
                mask = img == lab
                v = mask.sum() * vv
                want = t["volumes_mm3"][key][name]
                rel = (v - want) / want
                print(f"     {key} {name}: voxels {v:.2f} mm^3, analytic {want:.2f} mm^3, {100 * rel:+.3f} %")
                check(abs(rel) < 0.01, f"{tag}: {key} {name} voxel volume within 1 % of analytic")
                check(abs(v - t["voxel_volumes_mm3"][key][name]) < 1e-6 * want, f"{tag}: {key} {name} voxel volume in truth")
                _, ncomp = ndi.label(mask)
                check(ncomp == 1, f"{tag}: {key} {name} is one connected component ({ncomp})")
        mc1_whole = t["volumes_mm3"]["reference"]["MC1"]
        check(t["volumes_mm3"]["detail"]["MC1"] < 0.9 * mc1_whole, f"{tag}: MC1 is cut by the detail field of view")
        check(abs(t["volumes_mm3"]["detail"]["TZ"] - t["volumes_mm3"]["reference"]["TZ"]) < 1e-6 * mc1_whole,
              f"{tag}: TZ is whole in the detail image")
        for name in LABELS:
            mv, sv = t["mesh_volumes_mm3"][name], t["volumes_mm3"]["reference"][name]
            check(abs(mv - sv) < 1e-3 * sv, f"{tag}: {name} sampled and mesh volumes agree to 0.1 %")

        # --- MC1 and TZ do not touch; gap about 2.2 mm
        for img, aff, key in ((ref, aref, "reference"), (det, adet, "detail")):
            tz, mc1 = img == 1, img == 2
            touch = ndi.binary_dilation(tz, structure=np.ones((3, 3, 3), bool)) & mc1
            check(not touch.any(), f"{tag}: {key}: MC1 and TZ do not touch")
        tz, mc1 = ref == 1, ref == 2
        vox = np.sqrt((aref[:3, :3] ** 2).sum(axis=0))
        dist = ndi.distance_transform_edt(~tz, sampling=vox)
        gap = dist[mc1].min()
        print(f"     reference TZ-MC1 voxel gap {gap:.3f} mm")
        check(1.5 < gap < 2.6, f"{tag}: TZ-MC1 gap in the reference image about 2.2 mm ({gap:.2f})")
        for other in (3, 4):
            check(not (ndi.binary_dilation(ref == other, structure=np.ones((3, 3, 3), bool)) & (ref != other) & (ref > 0)).any(),
                  f"{tag}: MC{other - 1} touches no other bone")

        # --- truth transforms are rigid
        keys = ["tz_frame", "mc1_frame", "mc1_body", "mc2_frame", "mc3_frame", "pose_tz", "pose_mc1",
                "reference_placement", "detail_placement", "mc1_reference_flexion", "mc1_reference_abduction",
                "mc1_reference_posture", "mc1_detail_extra_flexion", "mc1_detail_posture"]
        for k in keys:
            m = mat(t, k)
            r = m[:3, :3]
            ok = (m.shape == (4, 4) and np.abs(r.T @ r - np.eye(3)).max() < 1e-12
                  and abs(np.linalg.det(r) - 1) < 1e-12 and np.array_equal(m[3], [0, 0, 0, 1]))
            check(ok, f"{tag}: {k} is rigid to 1e-12")
        check(np.allclose(mat(t, "tz_frame"), mat(t, "reference_placement"), atol=0), f"{tag}: tz_frame = placement")
        pm = mat(t, "pose_mc1")
        want = (mat(t, "mc1_body") @ np.linalg.inv(mat(t, "detail_placement") @ mat(t, "mc1_detail_posture")))
        check(np.allclose(pm, want, atol=1e-9), f"{tag}: pose_mc1 consistent with the motions")
        check(np.allclose(mat(t, "mc1_body") @ np.linalg.inv(mat(t, "mc1_reference_posture")),
                          mat(t, "reference_placement"), atol=1e-9), f"{tag}: mc1_body = placement * posture")
        # the TZ apex is on the saddle at (0, rho, 0) of the TZ frame
        apex = mat(t, "tz_frame") @ np.array([0, t["rho"], 0, 1.0])
        check(np.allclose(apex[:3], t["tz_apex"], atol=1e-9), f"{tag}: tz_apex = frame (0, rho, 0)")

        # --- poses: detail voxel centres of a bone land inside that bone in the reference
        inv_ref = np.linalg.inv(aref)
        for name, key in (("TZ", "pose_tz"), ("MC1", "pose_mc1")):
            ijk = np.argwhere(det == LABELS[name]).astype(float)
            x = centres(adet, ijk)
            y = x @ mat(t, key)[:3, :3].T + mat(t, key)[:3, 3]
            idx = np.rint(y @ inv_ref[:3, :3].T + inv_ref[:3, 3]).astype(int)
            inside = np.all((idx >= 0) & (idx < np.array(ref.shape)), axis=1)
            hit = np.zeros(len(idx), bool)
            hit[inside] = ref[tuple(idx[inside].T)] == LABELS[name]
            frac = hit.mean()
            print(f"     {key}: {100 * frac:.2f} % of detail {name} voxels land in reference {name}")
            check(frac > 0.97, f"{tag}: {key} maps detail {name} into reference {name} (> 97 %)")

        # --- mc1_frame: PCA of the MC1 voxels agrees with the surface PCA
        ijk = np.argwhere(ref == 2).astype(float)
        x = centres(aref, ijk)
        w, v = np.linalg.eigh(np.cov((x - x.mean(0)).T))
        axis = v[:, np.argmax(w)]
        fy = mat(t, "mc1_frame")[:3, 1]
        ang = np.degrees(np.arccos(min(1.0, abs(axis @ fy))))
        check(ang < 2.0, f"{tag}: MC1 long axis of the voxels within 2 deg of mc1_frame y ({ang:.2f})")
        tzc = np.array(t["anatomical_axes"]["tz_centroid"])
        check((tzc - mat(t, "mc1_frame")[:3, 3]) @ fy < 0, f"{tag}: mc1_frame y points away from the TZ")
        check(mat(t, "mc1_frame")[:3, 0] @ mat(t, "tz_frame")[:3, 0] > 0, f"{tag}: mc1_frame x . x_TZ > 0")
        pal = np.array(t["anatomical_axes"]["palmar"])
        check(pal @ mat(t, "tz_frame")[:3, 0] > 0.9, f"{tag}: anatomical palmar is about x_TZ")

        # --- the TZ saddle from the label boundary near the apex: radius rho along x
        tzm = ref == 1
        bnd = tzm & ~ndi.binary_erosion(tzm)
        x = centres(aref, np.argwhere(bnd).astype(float))
        fr = np.linalg.inv(mat(t, "tz_frame"))
        p = x @ fr[:3, :3].T + fr[:3, 3]
        sel = (np.abs(p[:, 0]) < 6) & (np.abs(p[:, 2]) < 6) & (p[:, 1] > 15)
        px, py, pz = p[sel].T
        design = np.stack([np.ones_like(px), px, pz, px * px, pz * pz, px * pz], axis=1)
        coef, *_ = np.linalg.lstsq(design, py, rcond=None)
        r_x, r_z = -1 / (2 * coef[3]), 1 / (2 * coef[4])
        print(f"     saddle fit from {sel.sum()} boundary voxels: rho {r_x:.2f} mm, kappa {r_z:.2f} mm")
        check(abs(r_x - t["rho"]) < 0.1 * t["rho"], f"{tag}: TZ saddle radius along x about rho")
        check(abs(r_z - t["kappa"]) < 0.15 * t["kappa"], f"{tag}: TZ saddle radius along z about kappa")

    # --- mirror: the exact mirror image in scanner space
    m = run("mirror", "--mirror")
    tm, ta = truth(m), truth(a)
    check(tm["side"] == "left" and ta["side"] == "right", "side recorded")
    check(np.allclose(mat(tm, "scanner_from_right"), np.diag([-1.0, 1, 1, 1])), "scanner_from_right of a left hand")
    for k in ("tz_frame", "mc1_frame", "pose_tz", "pose_mc1"):
        check(tm[k] == ta[k], f"mirror: {k} in right-hand space equals the right hand's")
    flip = np.diag([-1.0, 1, 1, 1])
    for f in FILES[:2]:
        dl, al = load(m, f)
        dr, ar = load(a, f)
        check(dl.shape == dr.shape, f"mirror: {f} same shape")
        # every voxel of the left image, mapped to mm and x-negated, is the
        # centre of a voxel of the right image with the same label
        rng = np.random.default_rng(0)
        nz = np.argwhere(dl > 0)
        bg = np.argwhere(dl == 0)
        ijk = np.concatenate([nz, bg[rng.choice(len(bg), size=min(len(bg), 200000), replace=False)]])
        xl = centres(al, ijk.astype(float))
        xr = xl @ flip[:3, :3].T
        inv = np.linalg.inv(ar)
        idx = xr @ inv[:3, :3].T + inv[:3, 3]
        ri = np.rint(idx).astype(int)
        check(np.abs(idx - ri).max() < 1e-3, f"mirror: {f}: mirrored centres are voxel centres of the right image")
        ok = np.all((ri >= 0) & (ri < np.array(dr.shape)), axis=1).all()
        check(ok, f"mirror: {f}: within the right image")
        if ok:
            check(np.array_equal(dl[tuple(ijk.T)], dr[tuple(ri.T)]), f"mirror: {f}: labels equal")
        check(np.linalg.det(al[:3, :3]) > 0, f"mirror: {f}: affine stays right-handed in index order")

    # --- perturbations: noise, holes, islands
    p = run("perturbed", "--noise", "0.05", "--holes", "3", "--islands", "4")
    tp = truth(p)
    for k in ("reference_placement", "detail_placement", "mc1_frame", "pose_tz", "pose_mc1"):
        check(tp[k] == ta[k], f"perturbed: {k} unchanged by the perturbations")
    for f, key, labels in (("reference.nii.gz", "reference", (1, 2, 3, 4)), ("detail.nii.gz", "detail", (1, 2))):
        dp, _ = load(p, f)
        dc, _ = load(a, f)
        rec = tp["perturbations"][key]
        changed = (dp != dc).sum()
        check(rec["noise_flipped"] == round(0.05 * rec["boundary_voxels"]), f"perturbed {key}: 5 % of boundary voxels flipped")
        check(changed > 0.5 * rec["noise_flipped"], f"perturbed {key}: the image changed ({changed} voxels)")
        check(len(rec["holes"]) == 3 and len(rec["islands"]) == 4, f"perturbed {key}: 3 holes, 4 islands recorded")
        check(all(h["voxels"] > 0 for h in rec["holes"] + rec["islands"]), f"perturbed {key}: every hole/island has voxels")
        ncomp = sum(ndi.label(dp == lab)[1] for lab in labels)
        check(ncomp >= len(labels) + 4, f"perturbed {key}: islands are extra components ({ncomp})")
        # the holes are enclosed cavities of their bone
        for h in rec["holes"]:
            lab = LABELS[h["bone"]]
            filled = ndi.binary_fill_holes(dp == lab)
            check(filled.sum() > (dp == lab).sum(), f"perturbed {key}: hole in {h['bone']} is a cavity")

    # --- command line
    r = subprocess.run([EXE, "--help"], capture_output=True, text=True)
    check(r.returncode == 0 and "--seed" in r.stdout and "[1]" in r.stdout, "--help shows the options and defaults")
    for bad in ([], ["--noise", "2", "x"], ["--seed", "-1", "x"], ["--islands", "a", "x"], ["--bogus", "x"],
                ["x", "y"], ["--seed"]):
        r = subprocess.run([EXE, *bad], capture_output=True, text=True)
        check(r.returncode == 2 and r.stderr.startswith("saddle-phantom: "), f"usage error {bad} -> exit 2")
    rep = os.path.join(TMP, "report.json")
    run("withreport", "--report", rep, "--seed", "3")
    with open(rep) as fh:
        rj = json.load(fh)
    check(rj["stage"] == "saddle-phantom" and rj["parameters"]["seed"] == 3, "report written")

    print(f"{len(failures)} failures")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
