"""saddle-ingest against nibabel: inputs written by nibabel (NIfTI-1, NIfTI-2,
both byte orders, sform / qform-only / pixdim-only geometry, several
datatypes), outputs read back by nibabel; values must agree exactly and
affines to 1e-6 (relative to the magnitude; NIfTI-1 stores float32)."""
import json
import os
import shutil
import subprocess
import sys

import nibabel as nib
import numpy as np
from scipy import ndimage

BIN = os.environ.get("SADDLE_BIN", "build/bin")
TMP = os.path.join(os.environ.get("SADDLE_TMP", "/tmp"), "test_nifti_nibabel-%d" % os.getpid())
INGEST = os.path.join(BIN, "saddle-ingest")

failures = 0
checks = 0


def check(cond, what):
    global failures, checks
    checks += 1
    if not cond:
        failures += 1
        print("FAILED:", what, file=sys.stderr)


def close(a, b, rel=1e-6):
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= rel * np.maximum(1.0, np.abs(b))))


def oblique_affine(vox, t, sign=1.0):
    ax = np.array([0.3, -0.5, 0.8])
    ax /= np.linalg.norm(ax)
    th = 0.7
    k = np.array([[0, -ax[2], ax[1]], [ax[2], 0, -ax[0]], [-ax[1], ax[0], 0]])
    r = np.eye(3) + np.sin(th) * k + (1 - np.cos(th)) * k @ k
    a = np.eye(4)
    a[:3, :3] = r @ np.diag([vox[0], vox[1], vox[2] * sign])
    a[:3, 3] = t
    return a


def phantom_labels(shape, labels=(1, 2, 3, 4), extra=9):
    """Four blocks, each with a stray island, plus an ignored label."""
    d = np.zeros(shape, np.int32)
    nx, ny, nz = shape
    boxes = [
        (slice(2, 8), slice(2, 9), slice(2, 7)),
        (slice(9, 15), slice(2, 6), slice(3, 9)),
        (slice(2, 6), slice(10, 16), slice(1, 5)),
        (slice(8, 13), slice(10, 15), slice(6, 10)),
    ]
    for lab, box in zip(labels, boxes):
        d[box] = lab
    # islands: label 1 twice (3 + 1 voxels), label 2 once, label 4 diagonal-only
    d[nx - 2, ny - 2, 0:3] = labels[0]
    d[0, ny - 1, nz - 1] = labels[0]
    d[nx - 1, 0, nz - 1] = labels[1]
    d[13, 15, 10] = labels[3]          # touches (12, 14, 9) only at a corner
    d[0, 0, 0] = extra
    d[1, 0, 0] = extra
    return d


def expected_output(data, labels, bones, mirror):
    """Remap to 1..4, largest 6-connected component per bone, mirror, pad."""
    out = np.zeros(data.shape, np.uint8)
    dropped = {}
    for b, name in enumerate(("tz", "mc1", "mc2", "mc3")):
        if name not in bones:
            continue
        mask = data == labels[name]
        lab, n = ndimage.label(mask)          # default structure: 6-connectivity
        sizes = np.bincount(lab.ravel())[1:]
        keep = lab == (int(np.argmax(sizes)) + 1)
        out[keep] = b + 1
        dropped[name] = (int(n), int(mask.sum() - keep.sum()))
    if mirror:
        out = out[::-1, :, :]
    return np.pad(out, 1), dropped


def expected_affine(a, nx, mirror):
    a = np.array(a, float)
    if mirror:
        m = np.diag([-1.0, 1, 1, 1])
        f = np.eye(4)
        f[0, 0] = -1
        f[0, 3] = nx - 1
        a = m @ a @ f
    t = np.eye(4)
    t[:3, 3] = -1
    return a @ t


def run_ingest(inp, out, *opts, report=None):
    cmd = [INGEST] + list(opts)
    if report:
        cmd += ["--report", report]
    cmd += [inp, out]
    p = subprocess.run(cmd, capture_output=True, text=True)
    return p


def case(name, img, in_affine, labels=None, bones=("tz", "mc1", "mc2", "mc3"), side="right", suffix=".nii.gz",
         out_suffix=".nii.gz", endian=None):
    labels = labels or {"tz": 1, "mc1": 2, "mc2": 3, "mc3": 4}
    inp = os.path.join(TMP, name + suffix)
    out = os.path.join(TMP, name + "-out" + out_suffix)
    rep = os.path.join(TMP, name + ".json")
    img.to_filename(inp)
    if endian == ">":
        raw = open(inp, "rb").read() if suffix == ".nii" else None
        if raw is not None:
            check(raw[:4] in (b"\x00\x00\x01\x5c", b"\x00\x00\x02\x1c"), name + ": input is big-endian")
    opts = ["--labels", ",".join("%s=%d" % kv for kv in labels.items()), "--bones", ",".join(bones),
            "--side", side]
    p = run_ingest(inp, out, *opts, report=rep)
    check(p.returncode == 0, "%s: exit %d: %s" % (name, p.returncode, p.stderr.strip()))
    if p.returncode != 0:
        return
    check(p.stderr == "", name + ": quiet on success")
    src = nib.load(inp)
    data = np.asanyarray(src.dataobj)
    if data.ndim == 4:
        data = data[..., 0]
    want, dropped = expected_output(data, labels, bones, side == "left")
    res = nib.load(out)
    got = np.asanyarray(res.dataobj)
    check(isinstance(res, nib.Nifti1Image) and not isinstance(res, nib.Nifti2Image), name + ": output is NIfTI-1")
    check(got.dtype == np.uint8, name + ": output dtype uint8 (%s)" % got.dtype)
    check(got.shape == want.shape and np.array_equal(got, want), name + ": output labels")
    hdr = res.header
    check(int(hdr["sform_code"]) == 2 and int(hdr["qform_code"]) == 2, name + ": sform/qform codes 2")
    want_aff = expected_affine(in_affine, data.shape[0], side == "left")
    check(close(hdr.get_sform(), want_aff), name + ": output sform\n%s\nvs\n%s" % (hdr.get_sform(), want_aff))
    # the qform holds the rotation part: equal for orthogonal columns
    check(close(hdr.get_qform(), want_aff, 1e-5), name + ": output qform")
    check(close(res.affine, want_aff), name + ": nibabel's best affine")
    if side == "left":
        check(np.linalg.det(res.affine[:3, :3]) * np.linalg.det(np.asarray(in_affine)[:3, :3]) > 0,
              name + ": mirroring keeps the handedness of the index axes")
    # report
    r = json.load(open(rep))
    s = r["summary"]
    check(r["stage"] == "saddle-ingest", name + ": report stage")
    check(s["dims"] == list(want.shape) and s["dims_in"] == list(data.shape), name + ": report dims")
    check(s["mirrored"] == (side == "left"), name + ": report mirrored")
    check(close(s["affine_in"], in_affine), name + ": report input affine")
    check(close(s["voxel_size_mm"], np.linalg.norm(np.asarray(in_affine)[:3, :3], axis=0)), name + ": voxel size")
    vv = abs(np.linalg.det(np.asarray(in_affine)[:3, :3]))
    for b, bone in enumerate(("tz", "mc1", "mc2", "mc3")):
        if bone not in bones:
            check(bone not in s["bones"], name + ": unselected bone absent from report")
            continue
        bs = s["bones"][bone]
        n = int((want == b + 1).sum())
        check(bs["voxels"] == n, "%s: %s voxels %d vs %d" % (name, bone, bs["voxels"], n))
        check(abs(bs["volume_mm3"] - n * vv) <= 1e-5 * n * vv, name + ": volume")
        comps, dv = dropped[bone]
        check(bs["components"] == comps and bs["dropped_voxels"] == dv and bs["dropped_components"] == comps - 1,
              "%s: %s dropped %s vs %s" % (name, bone, bs, dropped[bone]))
        ijk = np.argwhere(want == b + 1)
        mm = nib.affines.apply_affine(res.affine, ijk)
        check(close(bs["bbox_mm"]["min"], mm.min(axis=0), 1e-5) and close(bs["bbox_mm"]["max"], mm.max(axis=0), 1e-5),
              name + ": bbox")
    # the mm geometry of every bone is the input's (mirrored in x for a left hand)
    for b, bone in enumerate(bones):
        lab = labels[bone]
        bi = ("tz", "mc1", "mc2", "mc3").index(bone)
        inner = want[1:-1, 1:-1, 1:-1]
        if side == "left":
            inner = inner[::-1]
        kept_in = np.argwhere(inner == bi + 1)
        c_in = nib.affines.apply_affine(in_affine, kept_in).mean(axis=0)
        c_out = nib.affines.apply_affine(res.affine, np.argwhere(got == bi + 1)).mean(axis=0)
        if side == "left":
            c_in[0] = -c_in[0]
        check(close(c_out, c_in, 1e-5), "%s: %s centroid %s vs %s (label %d)" % (name, bone, c_out, c_in, lab))
    return out


def main():
    if not os.path.exists(INGEST):
        print("saddle-ingest not built:", INGEST)
        return 77
    shutil.rmtree(TMP, ignore_errors=True)
    os.makedirs(TMP)
    shape = (17, 18, 12)
    base = phantom_labels(shape)

    # NIfTI-1, oblique anisotropic sform (code 2) that must win over a different qform
    a = oblique_affine((0.34, 0.38, 0.52), (-87.3, 12.55, 40.125))
    img = nib.Nifti1Image(base.astype(np.uint8), a)
    img.header.set_sform(a, code=2)
    img.header.set_qform(np.diag([2.0, 2.0, 2.0, 1.0]), code=1)
    out1 = case("n1-sform", img, a)
    case("n1-sform-plain", img, a, suffix=".nii", out_suffix=".nii")

    # determinism: same input, same bytes; gzip header without a time stamp
    if out1:
        again = os.path.join(TMP, "again.nii.gz")
        p = run_ingest(os.path.join(TMP, "n1-sform.nii.gz"), again)
        check(p.returncode == 0, "determinism run")
        b1 = open(out1, "rb").read()
        b2 = open(again, "rb").read()
        check(b1 == b2, "same input -> same output bytes")
        check(b1[:2] == b"\x1f\x8b" and b1[4:8] == b"\0\0\0\0", "gzip header has no time stamp")
    check(not [f for f in os.listdir(TMP) if f.startswith(".tmp-")], "no temporary files left")

    # NIfTI-2 (float64 srow), oblique anisotropic, int16
    a2 = oblique_affine((0.99, 0.52, 0.52), (10.0, -120.5, 33.3))
    img = nib.Nifti2Image(base.astype(np.int16), a2)
    img.header.set_sform(a2, code=1)
    img.header.set_qform(None, code=0)
    case("n2-sform", img, a2, suffix=".nii")
    case("n2-sform-gz", img, a2)

    # big-endian NIfTI-1 and NIfTI-2
    hdr = nib.Nifti1Header(endianness=">")
    img = nib.Nifti1Image(base.astype(">i2"), a, header=hdr)
    img.header.set_sform(a, code=2)
    case("n1-big-endian", img, a, suffix=".nii", endian=">")
    hdr = nib.Nifti2Header(endianness=">")
    img = nib.Nifti2Image(base.astype(">i4"), a2, header=hdr)
    img.header.set_sform(a2, code=2)
    case("n2-big-endian", img, a2, suffix=".nii", endian=">")

    # qform only (a rotation with negative determinant: qfac = -1)
    aq = oblique_affine((0.4, 0.5, 0.6), (5.5, 6.5, -7.5), sign=-1.0)
    img = nib.Nifti1Image(base.astype(np.uint8), None)
    img.header.set_qform(aq, code=1)
    img.header.set_sform(None, code=0)
    img.to_filename(os.path.join(TMP, "probe.nii"))
    q = nib.load(os.path.join(TMP, "probe.nii")).header.get_qform()
    check(close(q, aq, 1e-6), "nibabel keeps the qform")
    case("n1-qform", img, q)
    img = nib.Nifti2Image(base.astype(np.uint8), None)
    img.header.set_qform(aq, code=2)
    img.header.set_sform(None, code=0)
    case("n2-qform", img, aq, suffix=".nii")

    # pixdim only: SPEC §2 "voxel size only" = diag(pixdim), no origin shift
    # (nibabel's fall-back affine flips x and centres the volume; not ours)
    img = nib.Nifti1Image(base.astype(np.uint8), None)
    img.header.set_qform(None, code=0)
    img.header.set_sform(None, code=0)
    img.header.set_zooms((0.99, 0.52, 0.52))
    case("n1-pixdim", img, np.diag([0.99, 0.52, 0.52, 1.0]).astype(np.float32).astype(float))

    # labels > 255 and remapped labels; uint16 input
    big = phantom_labels(shape, labels=(300, 1000, 7, 65535), extra=2)
    img = nib.Nifti1Image(big.astype(np.uint16), a)
    case("n1-uint16", img, a, labels={"tz": 300, "mc1": 1000, "mc2": 7, "mc3": 65535})

    # float data holding integral labels (float32 and float64), 4-D with t = 1
    img = nib.Nifti1Image(base.astype(np.float32)[..., None], a)
    case("n1-float32-4d", img, a)
    img = nib.Nifti2Image(base.astype(np.float64), a2)
    case("n2-float64", img, a2)

    # a subset of the bones (the detail image), left hand
    img = nib.Nifti1Image(base.astype(np.uint8), a)
    case("n1-detail-left", img, a, bones=("tz", "mc1"), side="left")
    case("n1-left", img, a, side="left", suffix=".nii")
    # the same through subject.json
    subj = os.path.join(TMP, "subject.json")
    json.dump({"labels": {"tz": 1, "mc1": 2}, "side": "left", "crop_distance": 4}, open(subj, "w"))
    o1 = os.path.join(TMP, "subject-out.nii.gz")
    p = subprocess.run([INGEST, "--subject", subj, os.path.join(TMP, "n1-left.nii"), o1], capture_output=True, text=True)
    check(p.returncode == 0, "subject.json run: " + p.stderr)
    if p.returncode == 0:
        check(np.array_equal(np.asanyarray(nib.load(o1).dataobj),
                             np.asanyarray(nib.load(os.path.join(TMP, "n1-left-out.nii.gz")).dataobj)),
              "subject.json side=left mirrors")

    print("test_nifti_nibabel: %d checks, %d failed" % (checks, failures))
    if failures == 0:
        shutil.rmtree(TMP, ignore_errors=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
