"""saddle-ingest on invalid NIfTI input: each case exits 3 with exactly one
line on stderr that names the file, and leaves nothing in the output
directory (no output, no report, no .tmp-* file). Usage errors exit 2."""
import gzip
import os
import shutil
import struct
import subprocess
import sys

import nibabel as nib
import numpy as np

BIN = os.environ.get("SADDLE_BIN", "build/bin")
TMP = os.path.join(os.environ.get("SADDLE_TMP", "/tmp"), "test_nifti_bad-%d" % os.getpid())
INGEST = os.path.join(BIN, "saddle-ingest")

failures = 0
checks = 0


def check(cond, what):
    global failures, checks
    checks += 1
    if not cond:
        failures += 1
        print("FAILED:", what, file=sys.stderr)


def good_volume(dtype=np.uint8):
    d = np.zeros((12, 10, 8), dtype)
    d[2:6, 2:6, 2:6] = 1
    d[7:10, 2:6, 2:6] = 2
    d[2:6, 7:9, 2:6] = 3
    d[7:10, 7:9, 2:6] = 4
    a = np.diag([0.5, 0.6, 0.7, 1.0])
    a[:3, 3] = (-3, 4, 5)
    return d, a


def write_nifti1(path, data=None, dtype=np.uint8):
    d, a = good_volume(dtype)
    img = nib.Nifti1Image(d if data is None else data, a)
    img.to_filename(path)
    return path


def patch(path, offset, fmt, value, out=None):
    raw = bytearray(open(path, "rb").read())
    struct.pack_into(fmt, raw, offset, value)
    out = out or path
    open(out, "wb").write(bytes(raw))
    return out


def expect_fail(name, inp, code=3, opts=(), what=None, named=None):
    outdir = os.path.join(TMP, "out-" + name)
    os.makedirs(outdir)
    out = os.path.join(outdir, "out.nii.gz")
    rep = os.path.join(outdir, "out.json")
    p = subprocess.run([INGEST] + list(opts) + ["--report", rep, inp, out], capture_output=True, text=True)
    lines = p.stderr.splitlines()
    check(p.returncode == code, "%s: exit %d, want %d (%s)" % (name, p.returncode, code, p.stderr.strip()))
    if code == 3:
        check(len(lines) == 1, "%s: one line on stderr, got %r" % (name, p.stderr))
        check(bool(lines) and lines[0].startswith("saddle-ingest: " + (named or inp) + ": "),
              "%s: message names the file: %r" % (name, p.stderr))
        if what and lines:
            check(what in lines[0], "%s: message mentions %r: %r" % (name, what, lines[0]))
    else:
        check(bool(lines) and lines[0].startswith("saddle-ingest: "), "%s: usage message %r" % (name, p.stderr))
    left = os.listdir(outdir)
    check(left == [], "%s: output directory not empty: %s" % (name, left))
    check(p.stdout == "", name + ": nothing on stdout")


def main():
    if not os.path.exists(INGEST):
        print("saddle-ingest not built:", INGEST)
        return 77
    shutil.rmtree(TMP, ignore_errors=True)
    os.makedirs(TMP)
    j = lambda n: os.path.join(TMP, n)

    # the good file is accepted (the cases below differ from it in one thing)
    good = write_nifti1(j("good.nii"))
    outdir = j("out-good")
    os.makedirs(outdir)
    p = subprocess.run([INGEST, good, os.path.join(outdir, "o.nii.gz")], capture_output=True, text=True)
    check(p.returncode == 0 and p.stderr == "", "good file: %d %s" % (p.returncode, p.stderr))

    raw = open(good, "rb").read()
    # truncated: header fine, data short
    open(j("trunc.nii"), "wb").write(raw[: len(raw) - 100])
    expect_fail("truncated", j("trunc.nii"), what="truncated")
    # truncated inside the header
    open(j("trunc-hdr.nii"), "wb").write(raw[:200])
    expect_fail("truncated-header", j("trunc-hdr.nii"), what="truncated")
    # truncated compressed file (larger, incompressible-ish data)
    rng = np.random.default_rng(1)
    noisy = rng.integers(0, 5, size=(40, 40, 40)).astype(np.uint8)
    write_nifti1(j("noisy.nii.gz"), noisy)
    gz = open(j("noisy.nii.gz"), "rb").read()
    open(j("trunc.nii.gz"), "wb").write(gz[: len(gz) // 2])
    expect_fail("truncated-gz", j("trunc.nii.gz"))
    # corrupt compressed data (bytes flipped in the middle of the stream)
    bad = bytearray(gz)
    for k in range(len(bad) // 3, len(bad) // 3 + 64):
        bad[k] ^= 0x5A
    open(j("corrupt.nii.gz"), "wb").write(bytes(bad))
    expect_fail("corrupt-gz", j("corrupt.nii.gz"))
    # zero dimension (dim[2] = 0) and negative dimension
    patch(good, 44, "<h", 0, j("zero-dim.nii"))
    expect_fail("zero-dim", j("zero-dim.nii"), what="dimension 2")
    patch(good, 46, "<h", -4, j("neg-dim.nii"))
    expect_fail("negative-dim", j("neg-dim.nii"))
    # 4-D with more than one volume
    d, a = good_volume()
    nib.Nifti1Image(np.stack([d, d], axis=3), a).to_filename(j("4d.nii.gz"))
    expect_fail("4d", j("4d.nii.gz"), what="dim[4] = 2")
    # absurd size: 32767^3 voxels claimed
    x = patch(good, 42, "<h", 32767, j("huge.nii"))
    patch(x, 44, "<h", 32767)
    patch(x, 46, "<h", 32767)
    expect_fail("absurd", j("huge.nii"), what="absurd")
    # wrong datatypes: complex64 and RGB24, as nibabel writes them
    d, a = good_volume()
    nib.Nifti1Image(d.astype(np.complex64), a).to_filename(j("complex.nii.gz"))
    expect_fail("complex64", j("complex.nii.gz"), what="COMPLEX64")
    rgb = np.zeros(d.shape, dtype=[("R", "u1"), ("G", "u1"), ("B", "u1")])
    rgb["R"] = d
    nib.Nifti1Image(rgb, a).to_filename(j("rgb.nii"))
    check(nib.load(j("rgb.nii")).header.get_data_dtype().itemsize == 3, "nibabel wrote RGB24")
    expect_fail("rgb24", j("rgb.nii"), what="RGB24")
    # non-gzip content named .gz, gzip content named .nii
    shutil.copy(good, j("plain.nii.gz"))
    expect_fail("not-gzip", j("plain.nii.gz"), what="gzip")
    shutil.copy(j("noisy.nii.gz"), j("zipped.nii"))
    expect_fail("gzip-named-nii", j("zipped.nii"), what="gzip")
    # empty files, plain and "compressed"
    open(j("empty.nii"), "wb").close()
    expect_fail("empty", j("empty.nii"), what="empty")
    open(j("empty.nii.gz"), "wb").close()
    expect_fail("empty-gz", j("empty.nii.gz"), what="empty")
    # a gzip of nothing
    with gzip.open(j("nothing.nii.gz"), "wb"):
        pass
    expect_fail("gzip-of-nothing", j("nothing.nii.gz"))
    # missing file
    expect_fail("missing", j("missing.nii.gz"), what="No such file")
    # not NIfTI at all
    open(j("text.nii"), "w").write("hello\n" * 100)
    expect_fail("not-nifti", j("text.nii"))
    # ANALYZE-style (no magic)
    x = patch(good, 344, "4s", b"\0\0\0\0", j("analyze.nii"))
    expect_fail("no-magic", x, what="magic")
    # non-finite affine and pixdim
    x = patch(good, 280, "<f", float("nan"), j("nan-sform.nii"))
    expect_fail("nan-sform", x, what="non-finite")
    x = patch(good, 84, "<f", float("inf"), j("inf-pixdim.nii"))
    expect_fail("inf-pixdim", x, what="non-finite")
    # singular affine
    x = patch(good, 280, "<f", 0.0, j("singular.nii"))
    expect_fail("singular", x, what="singular")
    # labels: negative (int16), non-integral (float32), non-finite (float32)
    d, a = good_volume(np.int16)
    d[0, 0, 0] = -1
    write_nifti1(j("negative.nii.gz"), d)
    expect_fail("negative-label", j("negative.nii.gz"), what="outside")
    d, a = good_volume(np.float32)
    d[1, 2, 3] = 1.5
    write_nifti1(j("fraction.nii.gz"), d)
    expect_fail("non-integral-label", j("fraction.nii.gz"), what="(1, 2, 3)")
    # NaN or infinity in float data: an error naming the first such voxel
    # (issue 3 acceptance 8; libnifti's loader would have read it as 0)
    d[1, 2, 3] = 1.0
    d[2, 2, 2] = np.nan          # inside the TZ block
    d[4, 4, 4] = np.nan
    write_nifti1(j("nan.nii.gz"), d)
    expect_fail("nan-voxel", j("nan.nii.gz"), what="non-finite value (nan) at voxel (2, 2, 2)")
    d[2, 2, 2] = 1.0
    d[4, 4, 4] = 1.0
    d[3, 0, 0] = -np.inf
    write_nifti1(j("inf.nii"), d)
    expect_fail("inf-voxel", j("inf.nii"), what="non-finite value (inf) at voxel (3, 0, 0)")
    # the same for big-endian float64 data (byte-swapped on reading)
    d[3, 0, 0] = 0.0
    d64 = d.astype(">f8")
    d64[5, 4, 3] = np.nan
    big = nib.Nifti1Image(d64, good_volume()[1], header=nib.Nifti1Header(endianness=">"))
    big.to_filename(j("nan-be.nii.gz"))
    check(struct.unpack(">i", gzip.open(j("nan-be.nii.gz")).read(4))[0] == 348, "nan-be.nii.gz is big-endian")
    expect_fail("nan-voxel-big-endian", j("nan-be.nii.gz"), what="non-finite value (nan) at voxel (5, 4, 3)")
    d, a = good_volume(np.int32)
    d[4, 4, 4] = 70000
    write_nifti1(j("big-label.nii.gz"), d)
    expect_fail("label-out-of-range", j("big-label.nii.gz"), what="outside")
    # a required bone without voxels
    d, a = good_volume()
    d[d == 2] = 0
    write_nifti1(j("no-mc1.nii.gz"), d)
    expect_fail("missing-bone", j("no-mc1.nii.gz"), what="mc1")
    # a bone without voxels is fine when not selected
    outdir = j("out-no-mc1-ok")
    os.makedirs(outdir)
    p = subprocess.run([INGEST, "--bones", "tz,mc2", j("no-mc1.nii.gz"), os.path.join(outdir, "o.nii.gz")],
                       capture_output=True, text=True)
    check(p.returncode == 0, "unselected absent bone is fine: " + p.stderr)

    # usage errors: exit 2, nothing written
    expect_fail("usage-side", good, code=2, opts=["--side", "up"])
    expect_fail("usage-labels", good, code=2, opts=["--labels", "tz=0"])
    expect_fail("usage-labels2", good, code=2, opts=["--labels", "foo=3"])
    expect_fail("usage-dup", good, code=2, opts=["--labels", "tz=2"])
    expect_fail("usage-bones", good, code=2, opts=["--bones", "tz,xx"])
    expect_fail("usage-option", good, code=2, opts=["--frobnicate"])
    p = subprocess.run([INGEST, good], capture_output=True, text=True)
    check(p.returncode == 2, "one file only: exit %d" % p.returncode)
    p = subprocess.run([INGEST, "--help"], capture_output=True, text=True)
    check(p.returncode == 0 and "--labels" in p.stdout and "[right]" in p.stdout, "--help shows defaults")
    # bad subject.json: invalid data
    open(j("subject.json"), "w").write('{"side": "middle"}')
    expect_fail("subject-side", good, code=3, opts=["--subject", j("subject.json")], named=j("subject.json"))

    print("test_nifti_bad: %d checks, %d failed" % (checks, failures))
    if failures == 0:
        shutil.rmtree(TMP, ignore_errors=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
