"""Pose estimation speed and precision (issue 4, acceptance 6).

Ours: saddle-pose with the defaults (10^5 pose samples per run, 100 runs) on
the bone surfaces of the phantom (seed 1) and of the real bones
(../shared/data/opensim-hand voxelised by scripts/real-subject), MC1 first
and TZ with MC1's pose as --prior, refined against the detail labels, as
the pipeline runs them; wall time per
bone (median over repetitions), error of the averaged pose against the
truth (rotation angle, eq. 3.40, and the distance between the images of the
detail centroid), per-run SD.

Peer: Open3D's global registration (python3-open3d, Debian): FPFH features
on 1.2 mm voxel-downsampled clouds (once per bone), RANSAC on feature
matches (10^5 iterations, confidence 0.999, edge-length and distance
checkers) and point-to-plane ICP (0.8 mm) on the full clouds, with the same
vertex normals; PEER_RUNS runs with different seeds, averaged like ours
(geodesic L1 median of R, mean t); its time for 100 runs is the features
plus 100 x the median time of one run. Open3D has no symmetry check: on the
phantom TZ (exactly symmetric under a half turn) it lands on either pose.

Records: pose_<case>_{seconds,error_deg,error_mm,sd_deg,sd_mm}; an SD below
1e-6 is recorded as 1e-6 (the record's ratio divides by it)."""
import json
import os
import statistics
import subprocess
import sys
import time

import numpy as np

import benchlib as B

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))
import surface_tools as st  # noqa: E402

SRC = os.path.abspath(os.path.join(HERE, "..", ".."))
TMP = os.path.join(B.TMP, "pose")
REPS = min(B.RUNS, 3)
PEER_RUNS = 20
FLOOR = 1e-6


def make_surfaces(subjects, out, ids):
    targets = [os.path.join(out, i, "surfaces", img, b + ".ply")
               for i in ids for img in ("reference", "detail") for b in ("tz", "mc1")]
    subprocess.run(["make", "--no-print-directory", "-j2", "-f", "pipeline/Makefile", "BIN=" + B.BIN,
                    "SUBJECTS=" + subjects, "OUT=" + out] + targets, cwd=SRC, check=True, stdout=subprocess.DEVNULL)


def angdist(r1, r2):
    return float(np.degrees(np.arccos(np.clip((np.trace(np.asarray(r1).T @ np.asarray(r2)) - 1) / 2, -1, 1))))


def errors(R, t, c, truth):
    P = np.asarray(truth)
    return angdist(R, P[:3, :3]), float(np.linalg.norm(R @ c + t - (P[:3, :3] @ c + P[:3, 3])))


def l1_median(Rs):
    """Geodesic L1 median by Weiszfeld (as ours, independently written)."""
    from scipy.spatial.transform import Rotation as Rot
    costs = [sum(angdist(a, b) for b in Rs) for a in Rs]
    m = Rot.from_matrix(Rs[int(np.argmin(costs))])
    for _ in range(200):
        v = np.array([(Rot.from_matrix(R) * m.inv()).as_rotvec() for R in Rs])
        d = np.linalg.norm(v, axis=1)
        keep = d > 1e-12
        if not keep.any():
            break
        step = (v[keep] / d[keep, None]).sum(0) / (1 / d[keep]).sum()
        m = Rot.from_rotvec(step) * m
        if np.linalg.norm(step) < 1e-12:
            break
    return m.as_matrix()


def pose_surfaces(out, i, b):
    """What the pipeline's pose stage reads: the detail's final surface, the
    reference's accuracy-corrected one (pipeline/Makefile)."""
    return (os.path.join(out, i, "surfaces", "detail", b + ".ply"),
            os.path.join(out, i, "surfaces", "reference", b + "-corrected.ply"))


def ours(out, i, b, dest, prior=None):
    det, ref = pose_surfaces(out, i, b)
    labels = ["--labels", os.path.join(out, i, "volumes", "detail.nii.gz"), "--label", {"tz": "1", "mc1": "2"}[b]]
    cmd = [B.exe("pose")] + (["--prior", prior] if prior else []) + labels + [det, ref, dest]
    sec = B.median_command(cmd, REPS)
    with open(dest) as fp:
        return json.load(fp), sec


def peer(out, i, b):
    import open3d as o3d
    from open3d import pipelines
    reg = pipelines.registration

    def cloud(path):
        v, f = st.read_ply(path)
        pc = o3d.geometry.PointCloud()
        pc.points = o3d.utility.Vector3dVector(v)
        pc.normals = o3d.utility.Vector3dVector(st.vertex_normals(v, f))
        return pc

    src, dst = (cloud(p) for p in pose_surfaces(out, i, b))
    vox = 1.2
    t0 = time.perf_counter()
    sd, dd = src.voxel_down_sample(vox), dst.voxel_down_sample(vox)
    param = o3d.geometry.KDTreeSearchParamHybrid(radius=5 * vox, max_nn=100)
    fs, fd = reg.compute_fpfh_feature(sd, param), reg.compute_fpfh_feature(dd, param)
    t_feat = time.perf_counter() - t0
    Rs, ts, times = [], [], []
    for k in range(PEER_RUNS):
        o3d.utility.random.seed(k + 1)
        t0 = time.perf_counter()
        r = reg.registration_ransac_based_on_feature_matching(
            sd, dd, fs, fd, True, 1.5 * vox, reg.TransformationEstimationPointToPoint(False), 3,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * vox)],
            reg.RANSACConvergenceCriteria(100000, 0.999))
        ic = reg.registration_icp(src, dst, 0.8, r.transformation, reg.TransformationEstimationPointToPlane(),
                                  reg.ICPConvergenceCriteria(max_iteration=60))
        times.append(time.perf_counter() - t0)
        M = np.array(ic.transformation)
        Rs.append(np.array(M[:3, :3]))
        ts.append(np.array(M[:3, 3]))
    Rbar, tbar = l1_median(Rs), np.mean(ts, axis=0)
    n = len(Rs)
    sd_deg = (sum(angdist(Rbar, R) ** 2 for R in Rs) / (n - 1)) ** 0.5
    sd_mm = (sum(float(np.sum((tbar - t) ** 2)) for t in ts) / (n - 1)) ** 0.5
    c = np.asarray(src.points).mean(0)
    return Rbar, tbar, c, sd_deg, sd_mm, t_feat + 100 * statistics.median(times)


def main():
    os.makedirs(TMP, exist_ok=True)
    cases = []
    subjects, out = os.path.join(TMP, "subjects"), os.path.join(TMP, "out")
    if not os.path.exists(os.path.join(subjects, "phantom", "truth.json")):
        B.run([B.exe("phantom"), "--seed", "1", os.path.join(subjects, "phantom")])
    ids = ["phantom"]
    meshes = os.path.join(B.SHARED, "data", "opensim-hand")
    if os.path.isdir(meshes):
        if not os.path.exists(os.path.join(subjects, "opensim-hand", "truth.json")):
            B.run([os.path.join(SRC, "scripts", "real-subject"), B.BIN, meshes,
                   os.path.join(subjects, "opensim-hand")])
        ids.append("opensim-hand")
    else:
        print("bench_pose: %s absent, real bones skipped" % meshes, file=sys.stderr)
    make_surfaces(subjects, out, ids)
    try:
        import open3d  # noqa: F401
        have_peer = True
    except ImportError:
        have_peer = False
        print("bench_pose: python3-open3d is not installed: no peer figures", file=sys.stderr)
    for i in ids:
        with open(os.path.join(subjects, i, "truth.json")) as fp:
            truth = json.load(fp)
        mc1_json = os.path.join(TMP, i + "-mc1.json")
        for b in ("mc1", "tz"):
            o, sec = ours(out, i, b, os.path.join(TMP, "%s-%s.json" % (i, b)), mc1_json if b == "tz" else None)
            deg, mm = errors(np.asarray(o["R"]), np.asarray(o["t"]), np.asarray(o["centroid"]), truth["pose_" + b])
            name = "pose_%s_%s" % (i.replace("-", "_"), b)
            mine = {"seconds": sec, "error_deg": deg, "error_mm": mm, "sd_deg": max(o["sd_deg"], FLOOR),
                    "sd_mm": max(o["sd_mm"], FLOOR)}
            other = {}
            if have_peer:
                R, t, c, psd_deg, psd_mm, psec = peer(out, i, b)
                pdeg, pmm = errors(R, t, c, truth["pose_" + b])
                other = {"seconds": psec, "error_deg": pdeg, "error_mm": pmm, "sd_deg": max(psd_deg, FLOOR),
                         "sd_mm": max(psd_mm, FLOOR)}
            units = {"seconds": "s", "error_deg": "deg", "error_mm": "mm", "sd_deg": "deg", "sd_mm": "mm"}
            for k in ("seconds", "error_deg", "error_mm", "sd_deg", "sd_mm"):
                B.record("%s_%s" % (name, k), mine[k], units[k],
                         peer="open3d RANSAC+ICP (%d runs%s)" % (PEER_RUNS, ", time for 100" if k == "seconds" else "")
                         if other else None,
                         peer_value=other.get(k), runs=REPS if k == "seconds" else 1)
            B.record(name + "_seconds_vs_target", sec, "s", peer="issue 4 target (10 s)", peer_value=10.0, runs=REPS)
            cases.append(name)
    print("bench_pose: %d bones" % len(cases), file=sys.stderr)


if __name__ == "__main__":
    main()
