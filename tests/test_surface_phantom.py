"""SPEC §3 on the phantom's detail image (issue 3 acceptance 4 and 5):
saddle-ingest -> saddle-smooth (box 3) -> saddle-isosurface -> saddle-correct
-> saddle-laplace (1 and 3 iterations) -> saddle-quality, then saddle-dilate
(1.2 mm) and saddle-crop of each cartilage against the opposing bone.

Checks, on the phantoms of seeds 1 and 2, for MC1 and TZ: the correction
lowers the accuracy error E (thesis Table 3.2); one Laplacian iteration
lowers the edge-ratio SD and the mean curvature and three lower them
further (Table 3.3). The cropped patches are single connected open meshes;
in the phantom's own coordinates the TZ patch covers the whole saddle of
SPEC §10 (|x| <= 7, |z| <= 8 mm: every point of it within 1.8 mm of the
patch, the cartilage being 1.2 mm thick) although the detail image's MC1 is
flexed 15 degrees and its base has slid about 5 mm towards -x (the 4 mm
rule alone covers about 80 %; saddle-crop grows that contact zone over the
rest of the facet, crop.h), stays on the articular top (no part of the
block's sides more than 3 mm below the rim), and the MC1 patch lies on the
base, nothing of the shaft (which begins 14 mm from the base apex)."""
import json
import os
import sys

import numpy as np

import surface_tools as st

TMP0 = os.path.join(os.environ.get("SADDLE_TMP", "/tmp"), "test_surface_phantom")
TMP = TMP0
failures = []


PREFIX = ""


def check(cond, what):
    what = PREFIX + what
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        failures.append(what)


def p(name):
    return os.path.join(TMP, name)


def stage(verb, *args):
    r = st.run(verb, *args)
    if r.returncode != 0:
        print("saddle-%s %s\n%s" % (verb, " ".join(map(str, args)), r.stderr))
        raise SystemExit("saddle-%s failed with exit %d" % (verb, r.returncode))
    return r


def quality(mesh, labels, label):
    out = mesh + ".quality.json"
    stage("quality", "--labels", labels, "--label", label, "--report", out, mesh)
    with open(out) as fp:
        return json.load(fp)["summary"]


def transform(m, v):
    m = np.asarray(m)
    return v @ m[:3, :3].T + m[:3, 3]


def main():
    global TMP, PREFIX
    for verb in ("phantom", "ingest", "smooth", "isosurface", "correct", "laplace", "quality", "dilate", "crop"):
        if not os.access(st.exe(verb), os.X_OK):
            print("SKIP: %s is not built" % st.exe(verb))
            return 77
    for seed in (1, 2):
        TMP = os.path.join(TMP0, "seed%d" % seed)
        os.makedirs(TMP, exist_ok=True)
        PREFIX = "seed %d: " % seed
        one_phantom(seed)
    if failures:
        print("%d failure(s)" % len(failures))
        return 1
    print("all passed")
    return 0


def one_phantom(seed):
    stage("phantom", "--seed", seed, p("subject"))
    with open(p("subject/truth.json")) as fp:
        truth = json.load(fp)
    lab = p("detail.nii.gz")
    stage("ingest", "--bones", "tz,mc1", p("subject/detail.nii.gz"), lab)

    bones = {"TZ": 1, "MC1": 2}
    smoothed = {}
    for name, label in bones.items():
        sm = p("%s-smooth.nii.gz" % name)
        stage("smooth", "--label", label, "--box", 3, lab, sm)
        raw = p("%s-raw.ply" % name)
        stage("isosurface", sm, raw)
        corr = p("%s-corrected.ply" % name)
        stage("correct", "--label", label, lab, raw, corr)
        s1, s3 = p("%s-smooth1.ply" % name), p("%s-smooth3.ply" % name)
        stage("laplace", "--iterations", 1, corr, s1)
        stage("laplace", "--iterations", 3, corr, s3)
        q = {k: quality(path, lab, label) for k, path in (("raw", raw), ("corrected", corr), ("1x", s1), ("3x", s3))}
        print("%s (Table 3.2/3.3 layout)      E mean   E SD  signed | area mean  SD    | edge ratio mean SD | |H| mean SD"
              % name)
        for k in ("raw", "corrected", "1x", "3x"):
            x = q[k]
            print("  %-10s %8.3f %6.3f %+7.3f | %8.3f %6.3f | %6.2f %6.2f | %6.3f %6.3f" % (
                k, x["accuracy_mean"], x["accuracy_sd"], x["accuracy_signed_mean"], x["area_mean"], x["area_sd"],
                x["edge_ratio_mean"], x["edge_ratio_sd"], x["curvature_mean"], x["curvature_sd"]))
        check(q["corrected"]["accuracy_mean"] < q["raw"]["accuracy_mean"],
              "%s: the correction lowers E (%.3f -> %.3f mm)" % (name, q["raw"]["accuracy_mean"],
                                                                q["corrected"]["accuracy_mean"]))
        check(q["1x"]["edge_ratio_sd"] < q["corrected"]["edge_ratio_sd"] and
              q["3x"]["edge_ratio_sd"] < q["1x"]["edge_ratio_sd"],
              "%s: edge-ratio SD falls with 1 and 3 iterations (%.3f, %.3f, %.3f)" % (
                  name, q["corrected"]["edge_ratio_sd"], q["1x"]["edge_ratio_sd"], q["3x"]["edge_ratio_sd"]))
        check(q["1x"]["curvature_mean"] < q["corrected"]["curvature_mean"] and
              q["3x"]["curvature_mean"] < q["1x"]["curvature_mean"],
              "%s: mean curvature falls with 1 and 3 iterations (%.3f, %.3f, %.3f)" % (
                  name, q["corrected"]["curvature_mean"], q["1x"]["curvature_mean"], q["3x"]["curvature_mean"]))
        for k in q:
            check(q[k]["closed"] and q[k]["manifold"] and q[k]["genus"] == 0, "%s %s: closed genus-0 manifold" % (name, k))
        smoothed[name] = s1

    # cartilage: dilate by 1.2 mm (+1 Laplacian iteration), crop against the opposing bone
    patches = {}
    for name, other in (("TZ", "MC1"), ("MC1", "TZ")):
        cart = p("%s-cartilage.ply" % name)
        stage("dilate", smoothed[name], cart)
        patch = p("%s-patch.ply" % name)
        rep = p("%s-patch.json" % name)
        stage("crop", "--report", rep, cart, smoothed[other], patch)
        r = st.run("quality", patch)
        q = json.loads(r.stdout)["summary"]
        with open(rep) as fp:
            cj = json.load(fp)["summary"]
        check(q["components"] == 1 and not q["closed"] and q["boundary_edges"] > 0,
              "%s patch: one open component (%d faces, %.1f mm^2; %d selected in %d components)" % (
                  name, q["faces"], q["area_total"], cj["faces_selected"], cj["components"]))
        patches[name] = st.read_ply(patch)[0]

    # in the phantom's coordinates (detail_placement: phantom -> detail mm)
    place = np.asarray(truth["detail_placement"])
    rho, kappa = truth["rho"], truth["kappa"]
    tz = transform(np.linalg.inv(place), patches["TZ"])
    print("TZ patch in phantom coordinates: x %.1f..%.1f, y %.1f..%.1f, z %.1f..%.1f mm" % (
        tz[:, 0].min(), tz[:, 0].max(), tz[:, 1].min(), tz[:, 1].max(), tz[:, 2].min(), tz[:, 2].max()))
    from scipy.spatial import cKDTree
    xs, zs = np.meshgrid(np.arange(-10, 10.01, 0.5), np.arange(-10, 10.01, 0.5))
    xs, zs = xs.ravel(), zs.ravel()
    sad = np.stack([xs, np.sqrt(rho ** 2 - xs ** 2) + zs ** 2 / (2 * kappa), zs], 1)
    # distance of each saddle point (in detail mm) to the MC1 bone surface
    mc1_bone = st.read_ply(smoothed["MC1"])[0]
    dmc1, _ = cKDTree(mc1_bone).query(transform(place, sad))
    faced = dmc1 < 3.5
    d, _ = cKDTree(tz).query(sad)
    check(faced.sum() > 100 and d[faced].max() < 1.2 + 0.6,
          "TZ patch covers the %d saddle points that MC1 faces within 3.5 mm (farthest %.2f mm from the patch, "
          "cartilage 1.2)" % (faced.sum(), d[faced].max()))
    spec = (np.abs(xs) <= 7) & (np.abs(zs) <= 8)
    with open(p("TZ-patch.json")) as fp:
        cj = json.load(fp)["summary"]
    check(d[spec].max() < 1.2 + 0.6,
          "TZ patch covers the whole saddle of SPEC §10, |x| <= 7, |z| <= 8 (%d points, farthest %.2f mm from the "
          "patch; %.0f %% of it within 3.5 mm of MC1; contact zone %d faces, grown by %d)" % (
              spec.sum(), d[spec].max(), 100 * faced[spec].mean(), cj["faces_contact"], cj["faces_grown"]))
    xc = np.clip(tz[:, 0], -10, 10)
    rim = np.sqrt(rho ** 2 - xc ** 2) + np.clip(tz[:, 2], -10, 10) ** 2 / (2 * kappa)
    check((tz[:, 1] > rim - 3.0).all(), "TZ patch: on the articular top, nothing of the sides (lowest %.2f mm below "
          "the rim)" % (rim - tz[:, 1]).max())
    body = np.asarray(place) @ np.asarray(truth["mc1_detail_posture"])
    mc = transform(np.linalg.inv(body), patches["MC1"])
    apex = np.asarray(truth["geometry"]["MC1"]["apex"])
    axis = np.asarray(truth["geometry"]["MC1"]["shaft_axis"])
    along = (mc - apex) @ axis
    print("MC1 patch in MC1 body coordinates: %.1f..%.1f mm along the shaft from the base apex" % (along.min(),
                                                                                                  along.max()))
    check(along.max() < 10.0, "MC1 patch: on the base, nothing of the shaft (up to %.1f mm from the apex; the shaft "
          "begins at 14)" % along.max())


if __name__ == "__main__":
    sys.exit(main())
