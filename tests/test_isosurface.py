"""saddle-isosurface (SPEC §3 step 3; issue 3 acceptance 1 and 8).

1. Property test over random blob volumes (ellipsoid unions, blobs cut by
   the volume border, one-voxel features, thin sheets, two boxes touching at
   an edge or a corner; box filters n = 1, 3, 5, 7 and Gaussians; oblique,
   anisotropic and reflecting affines): saddle-smooth then saddle-isosurface,
   the PLY read back and checked for a closed, consistently and outward
   oriented 2-manifold (every edge in two faces, each directed edge once,
   every vertex link one cycle, positive enclosed volume), no duplicate or
   unused vertices, no degenerate or duplicate triangles; and compared with
   scikit-image's marching_cubes (lewiner, level 0.5) on the same float
   volume: vertex sets to 1e-5 voxel (KD-tree both ways), face count, area
   and enclosed volume to 1e-4 relative.
2. The phantom and the real bones (../shared/data/opensim-hand, voxelised
   with saddle-voxelize): the same properties and the same comparison, and
   scikit-image, vtkFlyingEdges3D and vtkMarchingCubes agree with ours.
3. Bad input: NaN in a float volume, no voxel above the level, usage.
4. (The case tables are generated at build time from Debian's scikit-image
   by scripts/gen-mc33-tables, so they equal scikit-image's by construction.)
"""
import json
import os
import shutil
import subprocess
import sys

import nibabel as nib
import numpy as np
from scipy.spatial import cKDTree
from skimage import measure

from surface_tools import read_ply

BIN = os.environ.get("SADDLE_BIN", "build/bin")
SRC = os.environ.get("SADDLE_SOURCE", ".")
SHARED = os.environ.get("SADDLE_SHARED", "../shared")
TMP = os.path.join(os.environ.get("SADDLE_TMP", "/tmp"), "test_isosurface-%d" % os.getpid())

failures = 0
checks = 0


def check(cond, what):
    global failures, checks
    checks += 1
    if not cond:
        failures += 1
        print("FAILED:", what, file=sys.stderr, flush=True)
    return cond


def exe(verb):
    return os.path.join(BIN, "saddle-" + verb)


def run(verb, *args):
    return subprocess.run([exe(verb)] + [str(a) for a in args], capture_output=True, text=True)


# ---- PLY (what mesh_write writes: binary little endian, double xyz, uchar/int faces) ----

# ---- mesh properties, independent of the C code ----

def area_volume(v, f):
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    cr = np.cross(b - a, c - a)
    return 0.5 * np.linalg.norm(cr, axis=1), float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def properties(v, f):
    """Dict of problems (all zero for a good surface) plus area and volume."""
    p = {}
    nv = len(v)
    p["bad_index"] = int(np.sum((f < 0) | (f >= nv)))
    p["repeated_index"] = int(np.sum((f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])))
    p["unused_vertices"] = nv - len(np.unique(f))
    p["duplicate_vertices"] = nv - len(np.unique(v, axis=0))
    p["duplicate_faces"] = len(f) - len(np.unique(np.sort(f, 1), axis=0))
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    _, cnt = np.unique(np.sort(e, 1), axis=0, return_counts=True)
    p["edges_not_in_two_faces"] = int(np.sum(cnt != 2))
    p["repeated_directed_edges"] = len(e) - len(np.unique(e, axis=0))
    areas, vol = area_volume(v, f)
    p["zero_area_faces"] = int(np.sum(~(areas > 0)))
    # vertex links: around v each face (v, a, b) maps a -> b; one cycle each
    if p["edges_not_in_two_faces"] == 0 and p["repeated_directed_edges"] == 0:
        corners = np.concatenate([f[:, [0, 1, 2]], f[:, [1, 2, 0]], f[:, [2, 0, 1]]])
        order = np.argsort(corners[:, 0], kind="stable")
        corners = corners[order]
        starts = np.flatnonzero(np.r_[True, corners[1:, 0] != corners[:-1, 0]])
        ends = np.r_[starts[1:], len(corners)]
        bad = 0
        for s, t in zip(starts, ends):
            nxt = dict(zip(corners[s:t, 1].tolist(), corners[s:t, 2].tolist()))
            x0 = corners[s, 1]
            x, n = nxt[x0], 1
            while x != x0 and n <= t - s:
                x = nxt.get(x, x0)
                n += 1
            bad += n != t - s
        p["nonmanifold_vertices"] = bad
    else:
        p["nonmanifold_vertices"] = -1
    p["nonpositive_volume"] = int(not vol > 0)
    return p, float(areas.sum()), vol


def to_index(v, affine):
    inv = np.linalg.inv(affine)
    return v @ inv[:3, :3].T + inv[:3, 3]


def skimage_mesh(S):
    """scikit-image on S (indexed [i, j, k]), padded by one zero voxel as
    saddle-isosurface does when needed; vertices in (i, j, k)."""
    A = np.ascontiguousarray(np.pad(S.astype(np.float32), 1).transpose(2, 1, 0))
    v, f, _, _ = measure.marching_cubes(A, 0.5, method="lewiner")
    return v[:, ::-1].astype(float) - 1.0, f.astype(np.int64)


def vtk_meshes(S):
    import vtk
    from vtk.util import numpy_support as ns
    vtk.vtkMultiThreader.SetGlobalMaximumNumberOfThreads(1)
    img = vtk.vtkImageData()
    img.SetDimensions(*S.shape)
    img.GetPointData().SetScalars(ns.numpy_to_vtk(np.asfortranarray(S, np.float32).ravel(order="F"), deep=1,
                                                  array_type=vtk.VTK_FLOAT))
    out = {}
    for cls in (vtk.vtkFlyingEdges3D, vtk.vtkMarchingCubes):
        mc = cls()
        mc.SetInputData(img)
        mc.SetValue(0, 0.5)
        mc.ComputeNormalsOff()
        mc.ComputeGradientsOff()
        mc.ComputeScalarsOff()
        mc.Update()
        pd = mc.GetOutput()
        v = ns.vtk_to_numpy(pd.GetPoints().GetData()).astype(float)
        f = ns.vtk_to_numpy(pd.GetPolys().GetConnectivityArray()).reshape(-1, 3).astype(np.int64)
        out[cls.__name__] = (v, f)
    return out


def same_surface(name, vi, f, v2, f2, tol_v=1e-5, tol_rel=1e-4, peer="scikit-image"):
    """Vertex sets (index space) to tol_v both ways, face count, area,
    |volume| to tol_rel relative."""
    # scikit-image returns float32: allow its rounding at large coordinates
    tol = max(tol_v, 2 * np.spacing(np.float32(np.abs(vi).max() + 1)))
    d1, _ = cKDTree(v2).query(vi)
    d2, _ = cKDTree(vi).query(v2)
    a1, vol1 = area_volume(vi, f)
    a2, vol2 = area_volume(v2, f2)
    a1, a2 = a1.sum(), a2.sum()
    ok = True
    ok &= check(len(vi) == len(v2) and d1.max() <= tol and d2.max() <= tol,
                "%s: vertex sets differ from %s (%d vs %d vertices, max distance %.3g / %.3g voxel)"
                % (name, peer, len(vi), len(v2), d1.max(), d2.max()))
    ok &= check(abs(len(f) - len(f2)) <= tol_rel * len(f2),
                "%s: %d faces, %s %d" % (name, len(f), peer, len(f2)))
    ok &= check(abs(a1 - a2) <= tol_rel * a2, "%s: area %.9g, %s %.9g" % (name, a1, peer, a2))
    ok &= check(abs(abs(vol1) - abs(vol2)) <= tol_rel * abs(vol2),
                "%s: volume %.9g, %s %.9g" % (name, vol1, peer, vol2))
    return ok


def surface_checks(name, ply, smoothed, compare=True):
    """Properties of ply; comparison with scikit-image on the volume smoothed."""
    v, f = read_ply(ply)
    img = nib.load(smoothed)
    aff = img.affine
    S = np.asarray(img.dataobj, dtype=np.float32)
    p, area, vol = properties(v, f)
    bad = {k: x for k, x in p.items() if x}
    check(not bad, "%s: surface problems %s" % (name, bad))
    vi = to_index(v, aff)
    if not compare:
        return v, f, vi, S
    v2, f2 = skimage_mesh(S)
    p2, _, _ = properties(v2, f2)
    p2.pop("nonpositive_volume")
    if any(x for x in p2.values()):
        # scikit-image's own mesh is broken here (Lewiner's tunnel tilings meeting
        # on a face: a double wall); saddle-isosurface opens it. Not comparable.
        skipped.append(name)
    else:
        same_surface(name, vi, f, v2, f2)
    return v, f, vi, S


skipped = []


def write_labels(path, lab, affine):
    img = nib.Nifti1Image(lab.astype(np.uint8), affine)
    img.set_sform(affine, code=2)
    img.set_qform(None, code=0)
    nib.save(img, path)


def random_affine(rng):
    vox = rng.uniform(0.3, 1.0, 3)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                  [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                  [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    a = np.eye(4)
    a[:3, :3] = r @ np.diag(vox)
    if rng.random() < 0.3:
        a[:3, 0] *= -1          # a reflecting affine (det < 0)
    a[:3, 3] = rng.uniform(-50, 50, 3)
    return a


def blob_volume(rng, kind):
    shape = tuple(int(s) for s in rng.integers(10, 34, 3))
    g = np.indices(shape).transpose(1, 2, 3, 0).astype(float)
    lab = np.zeros(shape, bool)
    if kind in ("ellipsoids", "border"):
        for _ in range(int(rng.integers(1, 5))):
            c = rng.uniform(0, np.array(shape)) if kind == "border" else rng.uniform(4, np.array(shape) - 4)
            r = rng.uniform(2, 8, 3)
            q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
            d = (g - c) @ q
            lab |= ((d / r) ** 2).sum(-1) < 1
        if kind == "border":        # make sure it is cut by the border
            lab[0, shape[1] // 3:2 * shape[1] // 3, shape[2] // 3:2 * shape[2] // 3] = True
    elif kind == "voxels":          # one-voxel features: single voxels, 1-voxel lines, a blob with spikes
        c = np.array(shape) / 2
        lab |= (((g - c) / 4) ** 2).sum(-1) < 1
        for _ in range(int(rng.integers(3, 12))):
            p = tuple(int(rng.integers(1, s - 1)) for s in shape)
            lab[p] = True
        i = int(rng.integers(1, shape[0] - 1))
        lab[i, 2:shape[1] - 2, int(c[2])] = True
    elif kind == "sheet":           # thin sheets, 1 to 3 voxels, random orientation
        n = rng.normal(size=3)
        n /= np.linalg.norm(n)
        d = (g - np.array(shape) / 2) @ n
        lab |= (np.abs(d) < rng.uniform(0.5, 1.6)) & ((((g - np.array(shape) / 2) / (np.array(shape) / 2.5)) ** 2).sum(-1) < 1)
    elif kind in ("edge", "corner"):    # two boxes touching at an edge or at a corner
        a = [int(rng.integers(2, s // 2 - 1)) for s in shape]
        m = [s // 2 for s in shape]
        lab[a[0]:m[0], a[1]:m[1], a[2]:shape[2] - 2 if kind == "edge" else m[2]] = True
        b = [int(rng.integers(m_ + 2, s - 1)) for m_, s in zip(m, shape)]
        lab[m[0]:b[0], m[1]:b[1], a[2]:shape[2] - 2 if kind == "edge" else b[2]] = True
        if kind == "corner":
            lab[m[0]:b[0], m[1]:b[1], a[2]:m[2]] = False
            lab[m[0]:b[0], m[1]:b[1], m[2]:b[2]] = True
    return lab


def property_test(rng, n):
    kinds = ["ellipsoids", "border", "voxels", "sheet", "edge", "corner"]
    filters = [["--box", "1"], ["--box", "3"], ["--box", "5"], ["--box", "7"], ["--gaussian", "0.8"],
               ["--gaussian", "1.3"]]
    done = 0
    for t in range(n):
        kind = kinds[t % len(kinds)]
        flt = filters[(t // len(kinds)) % len(filters)]
        lab = blob_volume(rng, kind)
        if not lab.any():
            continue
        aff = random_affine(rng) if t % 3 else np.diag([1.0, 1.0, 1.0, 1.0])
        name = "blob%03d-%s%s" % (t, kind, "".join(flt))
        lp, sp, pp, rp = (os.path.join(TMP, name + x) for x in (".nii.gz", "-smooth.nii", ".ply", ".json"))
        write_labels(lp, lab, aff)
        r = run("smooth", "--label", 1, *flt, lp, sp)
        if not check(r.returncode == 0, "%s: saddle-smooth failed: %s" % (name, r.stderr)):
            continue
        S = np.asarray(nib.load(sp).dataobj)
        if not (S > 0.5).any():     # smoothed away (small features, big filter)
            r = run("isosurface", sp, pp)
            check(r.returncode == 3 and not os.path.exists(pp), "%s: empty surface: exit %d" % (name, r.returncode))
            continue
        r = run("isosurface", "--report", rp, sp, pp)
        if not check(r.returncode == 0, "%s: saddle-isosurface failed: %s" % (name, r.stderr)):
            continue
        rep = json.load(open(rp))["summary"]
        check(rep["closed"] and rep["manifold"] and rep["oriented"], "%s: report says not closed" % name)
        check(rep["reflected_affine"] == bool(np.linalg.det(aff[:3, :3]) < 0), "%s: reflected_affine" % name)
        surface_checks(name, pp, sp)
        done += 1
    return done


def hard_cases(rng, n):
    """Float volumes written directly, full of ambiguous faces and ties:
    binary noise (every ambiguous face a tie; Lewiner's tunnel tilings meet
    on faces), quantised noise (values equal to the level), uniform noise."""
    aff = np.diag([0.7, 0.5, 0.9, 1.0])
    compared = 0
    for t in range(n):
        kind = ("binary", "quantised", "uniform")[t % 3]
        shape = tuple(int(s) for s in rng.integers(4, 14, 3))
        if kind == "binary":
            S = (rng.random(shape) < rng.uniform(0.3, 0.7)).astype(np.float32)
        elif kind == "quantised":
            S = (rng.integers(0, 5, shape) / 4.0).astype(np.float32)
        else:
            S = rng.random(shape).astype(np.float32)
        if not (S > 0.5).any():
            continue
        name = "hard%03d-%s" % (t, kind)
        sp, pp = os.path.join(TMP, name + ".nii"), os.path.join(TMP, name + ".ply")
        nib.save(nib.Nifti1Image(S, aff), sp)
        r = run("isosurface", sp, pp)
        if not check(r.returncode == 0, "%s: saddle-isosurface failed: %s" % (name, r.stderr)):
            continue
        v, f = read_ply(pp)
        p, _, _ = properties(v, f)
        bad = {k: x for k, x in p.items() if x}
        check(not bad, "%s: surface problems %s" % (name, bad))
        if (S == 0.5).any():
            continue        # scikit-image makes degenerate triangles there
        v2, f2 = skimage_mesh(S)
        p2, _, _ = properties(v2, f2)
        p2.pop("nonpositive_volume")
        if not any(x for x in p2.values()):
            same_surface(name, to_index(v, aff), f, v2, f2)
            compared += 1
    return compared


def bones_case(name, labels_path, labels, vtk_too):
    for lab in labels:
        sp = os.path.join(TMP, "%s-%d.nii" % (name, lab))
        pp = os.path.join(TMP, "%s-%d.ply" % (name, lab))
        r = run("smooth", "--label", lab, "--box", 7, labels_path, sp)
        if not check(r.returncode == 0, "%s label %d: saddle-smooth: %s" % (name, lab, r.stderr)):
            continue
        r = run("isosurface", sp, pp)
        if not check(r.returncode == 0, "%s label %d: saddle-isosurface: %s" % (name, lab, r.stderr)):
            continue
        v, f, vi, S = surface_checks("%s label %d" % (name, lab), pp, sp)
        if vtk_too:
            sk = skimage_mesh(S)
            vt = vtk_meshes(S)
            for peer, (v2, f2) in vt.items():
                same_surface("%s label %d" % (name, lab), vi, f, v2, f2, tol_rel=1e-6, peer=peer)
                same_surface("%s label %d scikit-image" % (name, lab), sk[0], sk[1], v2, f2, tol_rel=1e-6,
                             peer=peer)
        print("%s label %d: %d vertices, %d faces" % (name, lab, len(v), len(f)), flush=True)


def bad_input():
    aff = np.diag([0.5, 0.5, 0.5, 1.0])
    S = np.zeros((12, 12, 12), np.float32)
    S[3:9, 3:9, 3:9] = 1.0
    S[5, 5, 5] = np.nan
    p = os.path.join(TMP, "nan.nii")
    nib.save(nib.Nifti1Image(S, aff), p)
    out = os.path.join(TMP, "nan.ply")
    r = run("isosurface", "--report", out + ".json", p, out)
    check("nan" in r.stderr and "(5, 5, 5)" in r.stderr, "NaN volume: message %r" % r.stderr)
    check(r.returncode == 3, "NaN volume: exit %d, want 3" % r.returncode)
    check(len(r.stderr.strip().split("\n")) == 1 and r.stderr.startswith("saddle-isosurface: "),
          "NaN volume: message %r" % r.stderr)
    check(not os.path.exists(out) and not os.path.exists(out + ".json"), "NaN volume: output left behind")
    Z = np.full((8, 8, 8), 0.25, np.float32)
    p = os.path.join(TMP, "low.nii")
    nib.save(nib.Nifti1Image(Z, aff), p)
    if os.path.exists(out):
        os.remove(out)
    r = run("isosurface", p, out)
    check(r.returncode == 3 and "no voxel above level" in r.stderr and not os.path.exists(out),
          "no voxel above the level: exit %d %r" % (r.returncode, r.stderr))
    for args in (["--level"], ["--level", "x", p, out], ["--frobnicate", p, out], [p]):
        if os.path.exists(out):
            os.remove(out)
        r = run("isosurface", *args)
        check(r.returncode == 2 and not os.path.exists(out), "usage %s: exit %d" % (args, r.returncode))
    r = run("isosurface", "--help")
    check(r.returncode == 0 and "--level G" in r.stdout and "[0.5]" in r.stdout, "--help")
    # a volume above the level on its border: closed anyway, reported as padded
    B = np.zeros((10, 10, 10), np.float32)
    B[0:5, 2:8, 2:8] = 1.0
    p = os.path.join(TMP, "border.nii")
    nib.save(nib.Nifti1Image(B, aff), p)
    r = run("isosurface", "--report", out + ".json", p, out)
    if check(r.returncode == 0 and "warning" in r.stderr, "border volume: exit %d %r" % (r.returncode, r.stderr)):
        rep = json.load(open(out + ".json"))
        check(rep["summary"]["padded"] and rep["warnings"], "border volume: padding not reported")
        v, f = read_ply(out)
        pr, _, vol = properties(v, f)
        check(not any(pr.values()), "border volume: %s" % pr)
        # as scikit-image on the volume padded by one zero voxel
        v2, f2 = skimage_mesh(B)
        same_surface("border volume", to_index(v, aff), f, v2, f2)


def main():
    os.makedirs(TMP)
    if not os.path.exists(exe("isosurface")) or not os.path.exists(exe("smooth")):
        print("saddle-isosurface / saddle-smooth not built")
        return 1
    rng = np.random.default_rng(20240603)
    n = property_test(rng, 132)
    check(n >= 100, "only %d blob volumes gave a surface" % n)
    print("property test: %d blob volumes (%d not compared: scikit-image's mesh broken: %s)"
          % (n, len(skipped), ", ".join(skipped)), flush=True)
    check(len(skipped) <= n // 10, "too many volumes not compared with scikit-image")

    c = hard_cases(rng, 90)
    print("hard cases: 90 noise volumes, %d compared with scikit-image" % c, flush=True)
    check(c >= 30, "hard cases: only %d compared with scikit-image" % c)

    bad_input()

    ph = os.path.join(TMP, "phantom")
    r = run("phantom", "--seed", 3, ph)
    if check(r.returncode == 0, "saddle-phantom: %s" % r.stderr):
        bones_case("phantom reference", os.path.join(ph, "reference.nii.gz"), (1, 2, 3, 4), False)
        bones_case("phantom detail", os.path.join(ph, "detail.nii.gz"), (1, 2), False)

    real = os.path.join(SHARED, "data", "opensim-hand")
    if os.path.isdir(real) and os.path.exists(exe("voxelize")):
        vp = os.path.join(TMP, "real.nii.gz")
        r = run("voxelize", "--voxel", "0.34,0.38,0.34", vp,
                *["%d=%s" % (i + 1, os.path.join(real, b + ".ply")) for i, b in enumerate(("tz", "mc1", "mc2", "mc3"))])
        if check(r.returncode == 0, "saddle-voxelize: %s" % r.stderr):
            bones_case("real bones", vp, (1, 2, 3, 4), True)
    else:
        print("real bones: skipped (%s absent)" % real)

    print("%d checks, %d failed" % (checks, failures))
    if failures == 0:
        shutil.rmtree(TMP, ignore_errors=True)
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
