"""The surface stages as command-line programs (SPEC §8 conventions on §3
steps 5-10): --help with defaults, usage errors (exit 2), bad data (exit 3,
one line, no output file: empty mesh, NaN coordinates, a surface with a
hole where a closed one is needed, an absent label, an empty crop),
saddle-dilate moving every vertex by t along its normal, saddle-laplace's
methods and deterministic bytes, saddle-quality's JSON, saddle-crop's open
patch and saddle-slice's PNG (round contours on anisotropic voxels, bone
red and cartilage blue)."""
import json
import os
import sys

import nibabel
import numpy as np

import surface_tools as st

TMP = os.path.join(os.environ.get("SADDLE_TMP", "/tmp"), "test_surface_stages")
os.makedirs(TMP, exist_ok=True)
VERBS = ("correct", "laplace", "dilate", "crop", "quality", "slice")
failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        failures.append(what)


def path(name):
    return os.path.join(TMP, name)


def clean(*names):
    for n in names:
        if os.path.exists(path(n)):
            os.remove(path(n))


def leftovers():
    return [n for n in os.listdir(TMP) if n.startswith(".tmp-")]


def bad(verb, args, code, out, what, needle=None):
    """Run a stage that must fail with `code`, one line on stderr, no output."""
    clean(out)
    p = st.run(verb, *args)
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    ok = p.returncode == code and not os.path.exists(path(out)) and not leftovers()
    ok = ok and (code == 2 or (len(lines) == 1 and lines[0].startswith("saddle-%s: " % verb)))
    if needle:
        ok = ok and needle in p.stderr
    check(ok, "saddle-%s %s: exit %d (got %d), message %r" % (verb, what, code, p.returncode, p.stderr.strip()[:160]))


def sphere_volume(voxel, r, centre):
    voxel = np.asarray(voxel, float)
    half = np.ceil((r + 4) / voxel).astype(int)
    dim = 2 * half + 1
    origin = np.asarray(centre) - half * voxel + 0.13 * voxel
    aff = np.diag(list(voxel) + [1.0])
    aff[:3, 3] = origin
    g = [origin[a] + np.arange(dim[a]) * voxel[a] - centre[a] for a in range(3)]
    X, Y, Z = np.meshgrid(*g, indexing="ij")
    lab = (X * X + Y * Y + Z * Z <= r * r).astype(np.uint8)
    img = nibabel.Nifti1Image(lab, aff)
    img.set_sform(aff, code=2)
    img.set_qform(aff, code=2)
    return img


def main():
    for verb in VERBS:
        if not os.access(st.exe(verb), os.X_OK):
            print("FAIL: %s is not built" % st.exe(verb))
            return 1

    # --help: exit 0, usage and defaults on stdout
    defaults = {"correct": "[faces]", "laplace": "[explicit]", "dilate": "[1.2]", "crop": "[4]",
                "quality": "[faces]", "slice": "[4]"}
    for verb in VERBS:
        p = st.run(verb, "--help")
        check(p.returncode == 0 and "Usage: saddle-" + verb in p.stdout and defaults[verb] in p.stdout,
              "saddle-%s --help shows usage and defaults" % verb)

    # inputs
    centre = np.array([1.5, -2.0, 3.0])
    v, f = st.icosphere(4, 8.0, centre)
    st.write_ply(path("sphere.ply"), v, f)
    st.write_ply_ascii(path("empty.ply"), np.zeros((3, 3)), np.zeros((0, 3), int))
    vn = v.copy()
    vn[5, 1] = np.nan
    st.write_ply_ascii(path("nan.ply"), vn, f)
    st.write_ply(path("holed.ply"), v, f[5:])           # five faces missing: a hole
    img = sphere_volume((0.5, 0.5, 0.5), 8.0, centre)
    nibabel.save(img, path("labels.nii.gz"))
    img2 = sphere_volume((0.99, 0.52, 0.52), 8.0, centre)
    nibabel.save(img2, path("labels-aniso.nii.gz"))
    lab = path("labels.nii.gz")

    # usage errors
    bad("correct", ["--reference", "middle", "--label", 1, lab, path("sphere.ply"), path("o.ply")], 2, "o.ply",
        "bad --reference")
    bad("correct", [lab, path("sphere.ply"), path("o.ply")], 2, "o.ply", "without --label")
    bad("laplace", ["--method", "spectral", path("sphere.ply"), path("o.ply")], 2, "o.ply", "bad --method")
    bad("laplace", ["--lambda", 1.5, path("sphere.ply"), path("o.ply")], 2, "o.ply", "explicit lambda 1.5")
    bad("laplace", ["--iterations", "-1", path("sphere.ply"), path("o.ply")], 2, "o.ply", "negative iterations")
    bad("dilate", ["--thickness", "thick", path("sphere.ply"), path("o.ply")], 2, "o.ply", "bad --thickness")
    bad("crop", ["--box", "1,2,3", path("sphere.ply"), path("sphere.ply"), path("o.ply")], 2, "o.ply", "short --box")
    bad("crop", [path("sphere.ply"), "-", path("o.ply")], 2, "o.ply", "OPPOSING '-' without a region")
    bad("quality", ["--labels", lab, path("sphere.ply")], 2, "o.ply", "--labels without --label")
    bad("slice", [lab, path("o.png"), path("sphere.ply")], 2, "o.png", "without --index")
    bad("slice", ["--index", 5, "--axis", "x", lab, path("o.png"), path("sphere.ply")], 2, "o.png", "bad --axis")
    bad("slice", ["--index", 500, lab, path("o.png"), path("sphere.ply")], 2, "o.png", "index out of range")
    bad("slice", ["--index", 5, lab, path("o.png"), path("sphere.ply") + ":mauve"], 2, "o.png", "unknown colour")
    bad("laplace", ["--frobnicate", path("sphere.ply"), path("o.ply")], 2, "o.ply", "unknown option")

    # bad data: exit 3, one line, no output
    for verb, pre in (("laplace", []), ("dilate", []), ("quality", ["--report", path("o.ply")]),
                      ("correct", ["--label", 1, lab])):
        for name, needle in (("empty.ply", "empty"), ("nan.ply", "finite"), ("missing.ply", "missing.ply")):
            args = pre + [path(name)] + ([] if verb == "quality" else [path("o.ply")])
            bad(verb, args, 3, "o.ply", "on %s" % name, needle)
    bad("crop", [path("empty.ply"), path("sphere.ply"), path("o.ply")], 3, "o.ply", "empty mesh", "empty")
    bad("crop", [path("sphere.ply"), path("nan.ply"), path("o.ply")], 3, "o.ply", "NaN opposing", "finite")
    bad("correct", ["--label", 1, lab, path("holed.ply"), path("o.ply")], 3, "o.ply", "surface with a hole",
        "not closed")
    bad("correct", ["--label", 7, lab, path("sphere.ply"), path("o.ply")], 3, "o.ply", "absent label", "absent")
    bad("quality", ["--labels", lab, "--label", 7, "--report", path("o.json"), path("sphere.ply")], 3, "o.json",
        "absent label", "absent")
    bad("slice", ["--index", 5, lab, path("o.png"), path("nan.ply")], 3, "o.png", "NaN surface", "finite")
    far = v + np.array([0, 0, 100.0])
    st.write_ply(path("far.ply"), far, f)
    bad("crop", [path("sphere.ply"), path("far.ply"), path("o.ply")], 3, "o.ply", "nothing within reach",
        "no face within 4 mm")
    bad("crop", ["--box", "100,100,100,101,101,101", path("sphere.ply"), "-", path("o.ply")], 3, "o.ply",
        "empty box", "no face inside the box")

    # quality: open mesh reported (not refused), JSON on stdout, required keys
    p = st.run("quality", path("holed.ply"))
    try:
        q = json.loads(p.stdout)["summary"]
    except ValueError:
        q = {}
    check(p.returncode == 0 and q.get("closed") is False and q.get("genus") is None and q.get("boundary_edges", 0) > 0,
          "saddle-quality on a holed mesh: exit 0, closed false, genus null (JSON on stdout)")
    p = st.run("quality", "--labels", lab, "--label", 1, "--report", path("q.json"), path("sphere.ply"))
    with open(path("q.json")) as fp:
        rq = json.load(fp)
    q = rq["summary"]
    keys = ["vertices", "faces", "closed", "manifold", "genus", "area_mean", "area_sd", "edge_ratio_mean",
            "edge_ratio_sd", "curvature_mean", "curvature_sd", "accuracy_mean", "accuracy_sd",
            "accuracy_signed_mean", "volume", "voxel_volume"]
    check(p.returncode == 0 and all(k in q for k in keys) and rq["stage"] == "saddle-quality",
          "saddle-quality report has every key of the acceptance list")
    check(q["vertices"] == len(v) and q["faces"] == len(f) and q["closed"] and q["genus"] == 0,
          "quality: counts and topology of the icosphere")
    check(abs(q["volume"] - st.enclosed_volume(v, f)) < 1e-9 * abs(q["volume"]), "quality: enclosed volume")
    check(abs(q["curvature_mean"] * 8 - 1) < 0.05, "quality: icosphere r = 8 mean |H| %.4f ~ 1/8" % q["curvature_mean"])
    check(abs(q["voxel_volume"] - np.asarray(img.dataobj).sum() * 0.125) < 1e-6, "quality: voxel volume")

    # dilate: every vertex moves by t along its eq. 3.4 normal
    vr = v + 0.05 * np.sin(7 * v)                # not a sphere
    st.write_ply(path("bumpy.ply"), vr, f)
    p = st.run("dilate", "--thickness", 1.2, "--smooth-iterations", 0, "--report", path("d.json"),
               path("bumpy.ply"), path("dil0.ply"))
    vd, fd = st.read_ply(path("dil0.ply"))
    n = st.vertex_normals(vr, f)
    dev = np.abs(vd - (vr + 1.2 * n)).max()
    check(p.returncode == 0 and np.array_equal(fd, f) and dev < 1e-9,
          "saddle-dilate --smooth-iterations 0: v + 1.2 n to %.1e" % dev)
    p = st.run("dilate", path("sphere.ply"), path("dil.ply"))
    vd, _ = st.read_ply(path("dil.ply"))
    rr = np.linalg.norm(vd - centre, axis=1).mean()
    check(p.returncode == 0 and 9.0 < rr < 9.25, "saddle-dilate default: sphere r 8 -> %.3f (1.2 minus one smoothing)" % rr)

    # laplace: every method runs, output deterministic, taubin keeps volume
    vols = {}
    noisy = v + 0.1 * np.sin(13 * v[:, [1, 2, 0]])
    st.write_ply(path("noisy.ply"), noisy, f)
    for method in ("explicit", "taubin", "implicit"):
        outs = []
        for k in range(2):
            o = path("lap-%s-%d.ply" % (method, k))
            p = st.run("laplace", "--method", method, "--iterations", 3, "--report", path("lap.json"),
                       path("noisy.ply"), o)
            outs.append(open(o, "rb").read() if p.returncode == 0 else b"")
        vl, _ = st.read_ply(path("lap-%s-0.ply" % method))
        vols[method] = st.enclosed_volume(vl, f)
        check(outs[0] == outs[1] and outs[0] != b"", "saddle-laplace --method %s: deterministic bytes" % method)
    v0 = st.enclosed_volume(noisy, f)
    check(abs(vols["taubin"] - v0) < 0.2 * abs(vols["explicit"] - v0),
          "taubin keeps the volume (%.1f) better than explicit (%.1f), original %.1f" % (vols["taubin"],
                                                                                     vols["explicit"], v0))
    with open(path("lap.json")) as fp:
        lj = json.load(fp)
    check(lj["parameters"]["method"] == "implicit" and lj["parameters"]["lambda"] == 1.0,
          "laplace report: method and lambda")

    # crop: a sheet above the north pole selects one open cap
    sheet_v = np.array([[x, y, 8 + 3.0] for y in np.linspace(-15, 15, 31) for x in np.linspace(-15, 15, 31)])
    sheet_v += centre * [1, 1, 1]
    sf = []
    for j in range(30):
        for i in range(30):
            a = j * 31 + i
            sf += [(a, a + 1, a + 32), (a, a + 32, a + 31)]
    st.write_ply(path("sheet.ply"), sheet_v, np.array(sf))
    p = st.run("crop", "--report", path("c.json"), path("dil.ply"), path("sheet.ply"), path("crop.ply"))
    with open(path("c.json")) as fp:
        cj = json.load(fp)["summary"]
    p2 = st.run("quality", path("crop.ply"))
    cq = json.loads(p2.stdout)["summary"]
    vc, fc = st.read_ply(path("crop.ply"))
    check(p.returncode == 0 and cq["components"] == 1 and not cq["closed"] and cj["faces"] == len(fc),
          "saddle-crop: one open patch of %d faces" % len(fc))
    check((vc[:, 2] - centre[2] > 4.5).all(), "saddle-crop: only the cap near the sheet")

    # slice: anisotropic image, bone red, cartilage blue
    nibabel.save(img2, path("labels-aniso.nii.gz"))
    kc = int(round((centre[2] - img2.affine[2, 3]) / 0.52))
    png = path("slice.png")
    p = st.run("slice", "--axis", "k", "--index", kc, "--report", path("s.json"), path("labels-aniso.nii.gz"), png,
               path("sphere.ply") + ":red", path("dil.ply") + ":blue")
    check(p.returncode == 0 and os.path.exists(png), "saddle-slice writes %s" % png)
    from skimage import io
    im = io.imread(png)
    dim = img2.shape
    want_w, want_h = round(dim[0] * 0.99 / 0.52 * 4), round(dim[1] * 4)
    check(im.shape[:2] == (want_h, want_w), "slice: %dx%d pixels = voxels scaled to square mm pixels" % (im.shape[1],
                                                                                                       im.shape[0]))
    red = (im[..., 0] > 180) & (im[..., 1] < 90) & (im[..., 2] < 90)
    blue = (im[..., 2] > 180) & (im[..., 0] < 90)
    ppm = 4 / 0.52
    for name, mask, r in (("red", red, 8.0), ("blue", blue, 9.2)):
        ys, xs = np.nonzero(mask)
        wmm, hmm = (xs.max() - xs.min()) / ppm, (ys.max() - ys.min()) / ppm
        check(mask.sum() > 100 and abs(wmm - 2 * r) < 0.5 and abs(hmm - 2 * r) < 0.5,
              "slice: %s contour %.2f x %.2f mm (diameter %.1f)" % (name, wmm, hmm, 2 * r))
    with open(path("s.json")) as fp:
        sj = json.load(fp)
    check(all(s > 50 for s in sj["summary"]["segments"]), "slice report: segments per surface %s"
          % sj["summary"]["segments"])
    # the same slice chosen by a point (mm) or by a surface's centroid
    for opt, val in (("--through", "%r,%r,%r" % tuple(float(x) for x in centre)),
                     ("--through-centroid", path("sphere.ply"))):
        png2 = path("slice-through.png")
        p = st.run("slice", "--axis", "k", opt, val, "--report", path("s2.json"), path("labels-aniso.nii.gz"), png2,
                   path("sphere.ply") + ":red", path("dil.ply") + ":blue")
        with open(path("s2.json")) as fp:
            s2 = json.load(fp)
        check(p.returncode == 0 and s2["parameters"]["index"] == kc and open(png2, "rb").read() == open(png, "rb").read(),
              "saddle-slice %s: index %s (want %d), the same picture" % (opt, s2["parameters"]["index"], kc))
    p = st.run("slice", "--axis", "k", "--through", "0,0,1e4", path("labels-aniso.nii.gz"), path("o.png"),
               path("sphere.ply"))
    check(p.returncode == 3 and "outside the image" in p.stderr and not os.path.exists(path("o.png")),
          "saddle-slice --through a point outside the image: exit %d, %r" % (p.returncode, p.stderr.strip()))
    p = st.run("slice", "--index", kc, "--through", "0,0,0", path("labels-aniso.nii.gz"), path("o.png"),
               path("sphere.ply"))
    check(p.returncode == 2 and not os.path.exists(path("o.png")), "saddle-slice --index with --through: exit %d"
          % p.returncode)
    check(not leftovers(), "no temporary files left behind")

    if failures:
        print("%d failure(s)" % len(failures))
        return 1
    print("all passed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
