"""saddle-smooth (SPEC §3 steps 1-2, thesis eq. 3.6-3.8; issue 3 acceptance 2
and 8).

1. Box filter n = 1, 3, 5, 7, 9 against scipy.ndimage.uniform_filter (mode
   constant, cval 0) to 1e-6, on random label volumes of anisotropic shapes
   (including 1-voxel-thin ones) and oblique affines; the grid and affine are
   kept.
2. Gaussian against scipy.ndimage.gaussian_filter (mode constant, truncate 4
   and 2.5) to 1e-6.
3. A label touching the volume border: the output is padded by one empty
   voxel, mm positions kept, a warning in the report and on stderr.
4. Cost independent of n: the filter's own CPU time ("cpu_seconds" in the report,
   no file I/O) for n = 7 is at most 1.3 x that for n = 3 on a ~256^3
   volume, medians of 5 runs.
5. Bad input: an empty label (exit 3, one line, no output file), usage
   errors (exit 2), a float volume (exit 3).
"""
import json
import os
import shutil
import statistics
import subprocess
import sys

import nibabel as nib
import numpy as np
from scipy import ndimage

BIN = os.environ.get("SADDLE_BIN", "build/bin")
TMP = os.path.join(os.environ.get("SADDLE_TMP", "/tmp"), "test_smooth-%d" % os.getpid())
SMOOTH = os.path.join(BIN, "saddle-smooth")

failures = 0
checks = 0


def check(cond, what):
    global failures, checks
    checks += 1
    if not cond:
        failures += 1
        print("FAILED:", what, file=sys.stderr, flush=True)
    return cond


def run(*args):
    return subprocess.run([SMOOTH] + [str(a) for a in args], capture_output=True, text=True)


def write_labels(path, lab, affine):
    img = nib.Nifti1Image(lab.astype(np.uint16 if lab.max() > 255 else np.uint8), affine)
    img.set_sform(affine, code=2)
    img.set_qform(None, code=0)
    nib.save(img, path)


def oblique(rng):
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    a = np.eye(4)
    a[:3, :3] = q @ np.diag(rng.uniform(0.3, 1.0, 3))
    a[:3, 3] = rng.uniform(-40, 40, 3)
    return a


def smooth(lab, label, args, affine=None, name="v"):
    """Run saddle-smooth; returns (data, affine, report) or None."""
    affine = np.eye(4) if affine is None else affine
    lp = os.path.join(TMP, name + ".nii.gz")
    op = os.path.join(TMP, name + "-out.nii")
    rp = os.path.join(TMP, name + ".json")
    write_labels(lp, lab, affine)
    r = run("--label", label, *args, "--report", rp, lp, op)
    if not check(r.returncode == 0, "%s: exit %d: %s" % (name, r.returncode, r.stderr)):
        return None
    img = nib.load(op)
    check(img.get_data_dtype() == np.float32, "%s: output not float32" % name)
    return np.asarray(img.dataobj, dtype=np.float64), img.affine, json.load(open(rp)), r


def touches_border(b):
    return bool(b[0].any() or b[-1].any() or b[:, 0].any() or b[:, -1].any() or b[:, :, 0].any() or b[:, :, -1].any())


def reference(lab, label, kind, par, truncate=4.0):
    b = (lab == label).astype(np.float64)
    if touches_border(b):
        b = np.pad(b, 1)
    if kind == "box":
        return ndimage.uniform_filter(b, size=par, mode="constant", cval=0.0)
    return ndimage.gaussian_filter(b, sigma=par, mode="constant", cval=0.0, truncate=truncate)


def accuracy(rng):
    shapes = [(23, 17, 11), (40, 9, 31), (1, 20, 20), (15, 1, 14), (30, 28, 2), (64, 12, 12), (5, 5, 5)]
    for t in range(18):
        shape = shapes[t % len(shapes)] if t < len(shapes) else tuple(int(s) for s in rng.integers(1, 40, 3))
        lab = rng.integers(0, 4, shape)
        if t % 2:       # blobs away from the border as well
            lab = np.zeros(shape, int)
            inner = tuple(slice(2, s - 2) if s > 4 else slice(0, s) for s in shape)
            lab[inner] = rng.integers(0, 3, lab[inner].shape)
        if not (lab == 1).any():
            lab.flat[0] = 1
        aff = oblique(rng) if t % 3 else np.eye(4)
        for kind, par in (("box", 1), ("box", 3), ("box", 5), ("box", 7), ("box", 9)):
            res = smooth(lab, 1, ["--box", par], aff, "acc%02d-box%d" % (t, par))
            if res is None:
                continue
            out, oaff, rep, _ = res
            ref = reference(lab, 1, kind, par)
            name = "volume %d %s (box %d)" % (t, shape, par)
            if check(out.shape == ref.shape, "%s: shape %s, want %s" % (name, out.shape, ref.shape)):
                err = np.abs(out - ref).max()
                check(err <= 1e-6, "%s: max |ours - uniform_filter| = %.3g" % (name, err))
            pad = touches_border(lab == 1)
            check(rep["summary"]["padded"] == pad, "%s: padded %s, want %s" % (name, rep["summary"]["padded"], pad))
            want = aff.copy()
            if pad:
                want[:3, 3] -= aff[:3, :3] @ np.ones(3)
            check(np.allclose(oaff, want, atol=1e-5), "%s: affine\n%s\nwant\n%s" % (name, oaff, want))
        for sigma, trunc in ((0.8, 4.0), (1.5, 4.0), (2.2, 2.5)):
            args = ["--gaussian", sigma] + (["--truncate", trunc] if trunc != 4.0 else [])
            res = smooth(lab, 1, args, aff, "acc%02d-g%g" % (t, sigma))
            if res is None:
                continue
            out = res[0]
            ref = reference(lab, 1, "gauss", sigma, trunc)
            name = "volume %d %s (gaussian %g, truncate %g)" % (t, shape, sigma, trunc)
            if check(out.shape == ref.shape, "%s: shape" % name):
                err = np.abs(out - ref).max()
                check(err <= 1e-6, "%s: max |ours - gaussian_filter| = %.3g" % (name, err))


def border():
    lab = np.zeros((20, 16, 12), np.uint8)
    lab[0:6, 4:10, 3:8] = 2
    aff = np.diag([0.5, 0.6, 0.7, 1.0])
    aff[:3, 3] = (10, 20, 30)
    res = smooth(lab, 2, ["--box", 3], aff, "border")
    if res is None:
        return
    out, oaff, rep, r = res
    check(out.shape == (22, 18, 14), "border: shape %s, want (22, 18, 14)" % (out.shape,))
    check(rep["summary"]["padded"] is True and len(rep["warnings"]) == 1 and "border" in rep["warnings"][0],
          "border: report %s" % rep)
    check("warning" in r.stderr, "border: no warning on stderr: %r" % r.stderr)
    # voxel (0, 4, 3) of the input is voxel (1, 5, 4) of the output, same mm
    p_in = aff @ np.array([0, 4, 3, 1.0])
    p_out = oaff @ np.array([1, 5, 4, 1.0])
    check(np.allclose(p_in, p_out, atol=1e-5), "border: mm moved %s -> %s" % (p_in, p_out))
    # the pad layer stays below the level: the isosurface closes there
    check(out[0].max() < 0.5, "border: pad layer %.3g >= 0.5" % out[0].max())


def cost():
    n = 256
    g = np.indices((n, n, n), dtype=np.float32)
    c = n / 2
    lab = ((((g[0] - c) / 115) ** 2 + ((g[1] - c) / 100) ** 2 + ((g[2] - c) / 108) ** 2) < 1).astype(np.uint8)
    del g
    lp = os.path.join(TMP, "cost.nii")
    write_labels(lp, lab, np.eye(4))
    times = {3: [], 7: []}
    region = []
    for rep in range(5):
        for box in (3, 7):
            rp = os.path.join(TMP, "cost-%d.json" % box)
            r = run("--label", 1, "--box", box, "--report", rp, lp, os.path.join(TMP, "cost-out.nii"))
            if not check(r.returncode == 0, "cost: exit %d %s" % (r.returncode, r.stderr)):
                return
            s = json.load(open(rp))["summary"]
            times[box].append(s["cpu_seconds"])
            region = [h - l for l, h in zip(s["region_lo"], s["region_hi"])]
    t3, t7 = statistics.median(times[3]), statistics.median(times[7])
    print("cost on %d^3 (region %s voxels): n = 3 %.4f s, n = 7 %.4f s (CPU, medians of 5), ratio %.3f"
          % (n, "x".join(map(str, region)), t3, t7, t7 / t3), flush=True)
    check(t7 <= 1.3 * t3, "cost depends on n: n = 7 %.4f s > 1.3 x n = 3 %.4f s" % (t7, t3))


def bad_input():
    lab = np.zeros((10, 10, 10), np.uint8)
    lab[3:6, 3:6, 3:6] = 1
    lp = os.path.join(TMP, "bad.nii.gz")
    write_labels(lp, lab, np.eye(4))
    out = os.path.join(TMP, "bad-out.nii.gz")
    r = run("--label", 2, "--report", out + ".json", lp, out)
    check(r.returncode == 3, "empty label: exit %d, want 3" % r.returncode)
    check(r.stderr.count("\n") == 1 and r.stderr.startswith("saddle-smooth: ") and "no voxels with label 2" in r.stderr,
          "empty label: message %r" % r.stderr)
    check(not os.path.exists(out) and not os.path.exists(out + ".json"), "empty label: output left behind")
    usage = [[lp, out], ["--label", 1, "--box", 4, lp, out], ["--label", 1, "--box", 0, lp, out],
             ["--label", 1, "--box", 41, lp, out], ["--label", "x", lp, out], ["--label", 1, "--gaussian", -1, lp, out],
             ["--label", 1, "--box", 3, "--gaussian", 1, lp, out], ["--label", 1, lp], ["--label", 1, "--what", lp, out],
             ["--label"]]
    for args in usage:
        r = run(*args)
        check(r.returncode == 2 and not os.path.exists(out), "usage %s: exit %d" % (args, r.returncode))
    r = run("--help")
    check(r.returncode == 0 and "--box N" in r.stdout and "[7" in r.stdout and "--gaussian" in r.stdout, "--help")
    fp = os.path.join(TMP, "float.nii")
    nib.save(nib.Nifti1Image(lab.astype(np.float32) * 0.5, np.eye(4)), fp)
    r = run("--label", 1, fp, out)
    check(r.returncode == 3 and not os.path.exists(out), "float volume: exit %d %r" % (r.returncode, r.stderr))
    r = run("--label", 1, os.path.join(TMP, "missing.nii.gz"), out)
    check(r.returncode in (1, 3) and not os.path.exists(out), "missing input: exit %d" % r.returncode)


def main():
    os.makedirs(TMP)
    if not os.path.exists(SMOOTH):
        print("saddle-smooth not built")
        return 1
    rng = np.random.default_rng(7)
    accuracy(rng)
    border()
    bad_input()
    cost()
    print("%d checks, %d failed" % (checks, failures))
    if failures == 0:
        shutil.rmtree(TMP, ignore_errors=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
