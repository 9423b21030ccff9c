"""saddle-voxelize: an icosphere of r = 10 mm (edges about 0.33 mm) at 0.5 mm
voxels keeps its volume within 1 %; a moved copy (MOTION.json) gives the
same count; an oblique anisotropic grid classifies every voxel centre
exactly (up to the facetting of the sphere); a cube whose vertices and
edges lie on the sample lines gives exactly its volume (no double counted
edges or vertices); an open mesh is refused with exit 3 and one line; and,
when ../shared is present, the four real bones voxelise into one
6-connected component each within 3 % of their mesh volumes."""
import json
import os
import struct
import subprocess
import sys

import nibabel
import numpy as np
from scipy import ndimage

from surface_tools import icosphere, write_ply

BIN = os.environ.get("SADDLE_BIN", "build/bin")
TMP = os.path.join(os.environ.get("SADDLE_TMP", "/tmp"), "test_voxelize")
SHARED = os.environ.get("SADDLE_SHARED", "../shared")
EXE = os.path.join(BIN, "saddle-voxelize")
os.makedirs(TMP, exist_ok=True)

failures = []


def check(cond, what):
    print(("ok   " if cond else "FAIL ") + what)
    if not cond:
        failures.append(what)




def write_json(path, obj):
    with open(path, "w") as fp:
        json.dump(obj, fp)


def run(args):
    r = subprocess.run([EXE] + args, capture_output=True, text=True)
    return r.returncode, r.stdout, r.stderr


def voxelize(out, args, specs):
    rep = out.replace(".nii.gz", ".json")
    code, _, err = run(args + ["--report", rep, out] + specs)
    if code != 0:
        print(err)
        raise SystemExit("saddle-voxelize failed with %d" % code)
    img = nibabel.load(out)
    with open(rep) as fp:
        report = json.load(fp)
    return np.asarray(img.dataobj), img.affine, report


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


# --- help and usage ------------------------------------------------------
code, out, _ = run(["--help"])
check(code == 0 and "--supersample" in out and "[1]" in out, "--help shows options with defaults")
code, _, err = run(["only-output.nii.gz"])
check(code == 2, "missing LABEL=MESH is a usage error (exit %d)" % code)

# --- the sphere -----------------------------------------------------------
R = 10.0
v, f = icosphere(5, R)
edges = np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1)
print("icosphere: %d vertices, %d faces, edges %.3f .. %.3f mm" % (len(v), len(f), edges.min(), edges.max()))
centre = np.array([1.3, -2.1, 0.7])
sphere = os.path.join(TMP, "sphere.ply")
write_ply(sphere, v + centre, f)
exact = 4.0 / 3.0 * np.pi * R ** 3

lab, aff, rep = voxelize(os.path.join(TMP, "sphere.nii.gz"), ["--voxel", "0.5,0.5,0.5"], ["1=" + sphere])
n1 = int((lab == 1).sum())
vol1 = n1 * 0.125
entry = rep["summary"]["labels"][0]
print("sphere at 0.5 mm: %d voxels = %.2f mm^3, analytic %.2f, mesh %.2f, relative difference %+.4f %%"
      % (n1, vol1, exact, entry["mesh_volume_mm3"], 100 * (vol1 - exact) / exact))
check(abs(vol1 - exact) / exact < 0.01, "sphere volume within 1 %% (%.4f %%)" % (100 * (vol1 - exact) / exact))
check(entry["voxels"] == n1 and abs(entry["voxel_volume_mm3"] - vol1) < 1e-9, "report counts the voxels")
check(rep["summary"]["overlap_voxels"] == 0, "no overlap with one mesh")
# default field of view: bounding box + 3 mm
lo = aff[:3, 3] - 0.25
check(np.allclose(lo, centre - R - 3.0, atol=1e-6), "default field of view starts 3 mm before the bounding box")
# deterministic bytes
voxelize(os.path.join(TMP, "sphere2.nii.gz"), ["--voxel", "0.5,0.5,0.5"], ["1=" + sphere])
with open(os.path.join(TMP, "sphere.nii.gz"), "rb") as a, open(os.path.join(TMP, "sphere2.nii.gz"), "rb") as b:
    check(a.read() == b.read(), "same input, same output bytes")

# supersampling: N^3 sub-samples, labelled when at least half are inside;
# compared with the analytic sphere on an unaligned grid wherever no
# sub-sample falls in the shell between the facets and the sphere
sag = R - np.min(np.linalg.norm((v[f[:, 0]] + v[f[:, 1]] + v[f[:, 2]]) / 3, axis=1))
for N in (2, 3):
    labs, affs, _ = voxelize(os.path.join(TMP, "sphere_s%d.nii.gz" % N),
                             ["--voxel", "0.5,0.5,0.5", "--fov", "-10.1,-13.3,-9.77,12.9,10.1,12.2",
                              "--supersample", str(N)], ["1=" + sphere])
    ijk = np.indices(labs.shape).reshape(3, -1).T.astype(float)
    sub = (np.arange(N) + 0.5) / N - 0.5
    cnt = np.zeros(len(ijk))
    near = np.zeros(len(ijk), bool)
    for a in sub:
        for b in sub:
            for d in sub:
                dd = np.linalg.norm((ijk + [a, b, d]) @ affs[:3, :3].T + affs[:3, 3] - centre, axis=1)
                cnt += dd < R
                near |= np.abs(dd - R) <= sag + 1e-9
    ref = 2 * cnt >= N ** 3
    got = labs.reshape(-1) == 1
    wrong = int(np.sum(got[~near] != ref[~near]))
    vols = got.sum() * 0.125
    print("supersample %d: %.2f mm^3 (%+.4f %%), %d voxels differ from the analytic majority away from the facet shell"
          % (N, vols, 100 * (vols - exact) / exact, wrong))
    check(wrong == 0, "supersample %d: majority of N^3 sub-samples, exact away from the facet shell" % N)
    # an even N has ties (half inside), which the rule counts as inside: a small upward bias
    tol = 0.01 if N % 2 else 0.02
    check(abs(vols - exact) / exact < tol, "supersample %d: volume within %g %%" % (N, 100 * tol))

# --- a rotated and translated copy ----------------------------------------
Rm = rotation([1, 2, 3], 0.7)
t = np.array([25.0, -7.5, 12.25])
motion = os.path.join(TMP, "motion.json")
M = np.eye(4)
M[:3, :3] = Rm
M[:3, 3] = t
write_json(motion, {"matrix": M.tolist()})
# the same fixed, unaligned field of view around both positions, so the grid is not re-anchored
cmv = Rm @ centre + t
fov = ",".join("%.3f" % x for x in np.r_[np.minimum(centre, cmv) - 11.37, np.maximum(centre, cmv) + 11.93])
labf, afff, _ = voxelize(os.path.join(TMP, "sphere_fixed.nii.gz"), ["--voxel", "0.5,0.5,0.5", "--fov", fov],
                         ["7=" + sphere])
labm, affm, repm = voxelize(os.path.join(TMP, "sphere_moved.nii.gz"), ["--voxel", "0.5,0.5,0.5", "--fov", fov],
                            ["7=" + sphere + "@" + motion])
n1 = int((labf == 7).sum())
nm = int((labm == 7).sum())
print("moved sphere: %d voxels vs %d unmoved in the same grid (%+.3f %%)" % (nm, n1, 100.0 * (nm - n1) / n1))
check(abs(nm - n1) / n1 < 0.005, "moved copy has the same count within 0.5 %")
idx = np.argwhere(labm == 7)
cm = (affm[:3, :3] @ idx.mean(axis=0)) + affm[:3, 3]
check(np.linalg.norm(cm - cmv) < 0.05, "moved copy sits where the motion puts it")
bad = os.path.join(TMP, "notrigid.json")
M2 = M.copy()
M2[0, 0] *= 1.001
write_json(bad, {"matrix": M2.tolist()})
code, _, err = run(["--voxel", "0.5,0.5,0.5", os.path.join(TMP, "x.nii.gz"), "1=" + sphere + "@" + bad])
check(code == 3 and "notrigid.json" in err and "rigid" in err, "a non-rigid motion is refused: " + err.strip())

# --- an oblique, anisotropic grid -----------------------------------------
A = np.eye(4)
A[:3, :3] = rotation([-2, 1, 0.5], 0.6) @ np.diag([0.45, 0.6, 0.35])
A[:3, 3] = centre - A[:3, :3] @ np.array([35.0, 30.0, 40.0])
grid = os.path.join(TMP, "grid.json")
write_json(grid, {"affine": A.tolist(), "dim": [70, 60, 80]})
labo, affo, repo = voxelize(os.path.join(TMP, "sphere_oblique.nii.gz"), ["--grid", grid], ["2=" + sphere])
check(np.allclose(affo, A, atol=1e-5), "output affine is the grid's")
ijk = np.indices(labo.shape).reshape(3, -1).T
xyz = ijk @ A[:3, :3].T + A[:3, 3]
dist = np.linalg.norm(xyz - centre, axis=1)
inside = labo.reshape(-1, order="C") == 2
# facets lie between r cos(theta) and r; away from that shell the answer is exact
clear = np.abs(dist - R) > sag + 1e-9
wrong = int(np.sum(inside[clear] != (dist[clear] < R)))
volo = inside.sum() * abs(np.linalg.det(A[:3, :3]))
print("oblique grid: %d voxels, %.2f mm^3 (%+.3f %%), %d misclassified outside the %.4f mm facet shell"
      % (inside.sum(), volo, 100 * (volo - exact) / exact, wrong, sag))
check(wrong == 0, "oblique grid: every voxel centre away from the facet shell classified exactly")
check(abs(volo - exact) / exact < 0.01, "oblique grid volume within 1 %")

# --- a cube on the sample lines: vertices and edges hit exactly ------------
cv = np.array([[x, y, z] for z in (2.0, 8.0) for y in (2.0, 8.0) for x in (2.0, 8.0)])
# vertex i = x + 2y + 4z bits; faces wound outward, each square split along a diagonal
cf = np.array([[0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4],
               [2, 6, 7], [2, 7, 3], [0, 4, 6], [0, 6, 2], [1, 3, 7], [1, 7, 5]], dtype=np.int32)
cube = os.path.join(TMP, "cube.ply")
write_ply(cube, cv, cf)
gridc = os.path.join(TMP, "grid_unit.json")
write_json(gridc, {"affine": np.eye(4).tolist(), "dim": [12, 12, 12]})
labc, _, repc = voxelize(os.path.join(TMP, "cube.nii.gz"), ["--grid", gridc], ["1=" + cube])
nc = int((labc == 1).sum())
print("cube [2,8]^3 on a unit grid through its vertices: %d voxels, mesh volume %.1f"
      % (nc, repc["summary"]["labels"][0]["mesh_volume_mm3"]))
check(nc == 216, "cube with vertices on the sample lines: exactly 216 voxels")

# an octahedron whose six apexes (fans of four faces) and many face points lie
# exactly on sample lines: the tie-break must act like the infinitesimal shift
# (-d, +e, +e^2), d >> e >> e^2, of the sample point (i: a sample on a crossing
# is before it; j, k: simulation of simplicity)
ov = np.array([[8, 5, 5], [2, 5, 5], [5, 8, 5], [5, 2, 5], [5, 5, 8], [5, 5, 2]], float)
of = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]], np.int32)
octa = os.path.join(TMP, "octahedron.ply")
write_ply(octa, ov, of)
labo8, _, _ = voxelize(os.path.join(TMP, "octahedron.nii.gz"), ["--grid", gridc], ["1=" + octa])
g = np.indices(labo8.shape).reshape(3, -1).T.astype(float) - 5.0
on_face = int(np.sum(np.abs(g).sum(axis=1) == 3))
refo = (np.abs(g[:, 0] - 1e-6) + np.abs(g[:, 1] + 1e-9) + np.abs(g[:, 2] + 1e-12)) < 3
goto = labo8.reshape(-1) == 1
print("octahedron on the lattice: %d voxels, reference %d (%d lattice points exactly on its faces)"
      % (goto.sum(), refo.sum(), on_face))
check(np.array_equal(goto, refo), "octahedron with vertices and faces on sample points: exact tie-break")

# --- overlap: the later label wins -----------------------------------------
labv, _, repv = voxelize(os.path.join(TMP, "overlap.nii.gz"), ["--grid", gridc], ["1=" + sphere, "5=" + cube])
check((labv == 5).sum() == 216 and repv["summary"]["overlap_voxels"] > 0,
      "overlap: later label wins, %d overlap voxels reported" % repv["summary"]["overlap_voxels"])

# --- open mesh refused -----------------------------------------------------
openm = os.path.join(TMP, "open_sphere.ply")
write_ply(openm, v + centre, f[:-1])
out_open = os.path.join(TMP, "open.nii.gz")
if os.path.exists(out_open):
    os.remove(out_open)
code, _, err = run(["--voxel", "0.5,0.5,0.5", out_open, "1=" + openm])
lines = err.strip().splitlines()
print("open mesh: exit %d: %s" % (code, err.strip()))
check(code == 3 and len(lines) == 1 and "open_sphere.ply" in lines[0] and "not closed (3 boundary edges)" in lines[0],
      "open mesh: exit 3 with one line naming the file")
check(not os.path.exists(out_open), "no output after a failure")
flipped = os.path.join(TMP, "flipped_sphere.ply")
ff = f.copy()
ff[10] = ff[10][::-1]
write_ply(flipped, v, ff)
code, _, err = run(["--voxel", "0.5,0.5,0.5", out_open, "1=" + flipped])
check(code == 3 and "not consistently oriented" in err, "inconsistent orientation refused: " + err.strip())

# --- the real bones ----------------------------------------------------------
bones_dir = os.path.join(SHARED, "data", "opensim-hand")
if not os.path.isdir(bones_dir):
    print("skip real bones: %s absent" % bones_dir)
    if failures:
        sys.exit(1)
    sys.exit(77)
readme_volume = {"tz": 1256.4, "mc1": 3432.6, "mc2": 4450.2, "mc3": 3928.3}
names = ["tz", "mc1", "mc2", "mc3"]
specs = ["%d=%s" % (i + 1, os.path.join(bones_dir, n + ".ply")) for i, n in enumerate(names)]
labr, affr, repr_ = voxelize(os.path.join(TMP, "bones.nii.gz"), ["--voxel", "0.34,0.38,0.34"], specs)
vox = abs(np.linalg.det(affr[:3, :3]))
print("bones grid %s, voxel %.5f mm^3" % (labr.shape, vox))
check(repr_["summary"]["overlap_voxels"] == 0, "bones do not overlap")
six = ndimage.generate_binary_structure(3, 1)
for i, n in enumerate(names):
    mask = labr == i + 1
    _, ncomp = ndimage.label(mask, structure=six)
    vv = mask.sum() * vox
    rel = (vv - readme_volume[n]) / readme_volume[n]
    print("%s: %d voxels, %.1f mm^3 vs README %.1f (%+.2f %%), %d component(s)"
          % (n, mask.sum(), vv, readme_volume[n], 100 * rel, ncomp))
    check(ncomp == 1, "%s is one 6-connected component" % n)
    check(abs(rel) < 0.03, "%s voxel volume within 3 %% of the mesh volume" % n)

if failures:
    print("%d failure(s)" % len(failures))
    sys.exit(1)
print("all passed")
