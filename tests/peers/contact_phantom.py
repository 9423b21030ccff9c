"""Contact test configurations shared by the Simbody peer test and the
contact benchmark: meshes written as PLY (tests/surface_tools.py format),
the phantom's cartilage surfaces at the reference pose made by the real
surface stages, and runners for saddle-contact and the Simbody peer.

Frames: every surface is written in its own body frame, and the pose file
holds the pose of the MC1 surface frame in the TZ surface frame, the
convention of saddle-contact."""
import json
import os
import subprocess
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
import surface_tools as st  # noqa: E402

BIN = os.environ.get("SADDLE_BIN", "build/bin")


def exe(name):
    return os.path.join(BIN, name)


def write_pose(path, matrix, velocity=None, angular_velocity=None):
    d = {"matrix": np.asarray(matrix, float).tolist()}
    if velocity is not None:
        d["velocity"] = list(map(float, velocity))
    if angular_velocity is not None:
        d["angular_velocity"] = list(map(float, angular_velocity))
    with open(path, "w") as fp:
        json.dump(d, fp)


def rotation(axis, angle):
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def rigid(R, t):
    M = np.eye(4)
    M[:3, :3] = R
    M[:3, 3] = t
    return M


def box(lo, hi, n):
    """Closed box [lo, hi] (3-vectors) with n = (nx, ny, nz) cells per axis,
    outward normals, vertices shared on the lattice."""
    lo, hi, n = np.asarray(lo, float), np.asarray(hi, float), np.asarray(n, int)
    index, verts, faces = {}, [], []

    def vid(ijk):
        if ijk not in index:
            index[ijk] = len(verts)
            verts.append(lo + (hi - lo) * np.asarray(ijk, float) / n)
        return index[ijk]

    for axis in range(3):
        u, v = (axis + 1) % 3, (axis + 2) % 3
        for side in (0, n[axis]):
            for i in range(n[u]):
                for j in range(n[v]):
                    q = []
                    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        ijk = [0, 0, 0]
                        ijk[axis], ijk[u], ijk[v] = side, i + di, j + dj
                        q.append(vid(tuple(ijk)))
                    if side == 0:   # (u, v, axis) is right-handed: u x v = +axis, so reverse on the low side
                        q = q[::-1]
                    faces += [(q[0], q[1], q[2]), (q[0], q[2], q[3])]
    return np.array(verts), np.array(faces, int)


def sphere(R, level):
    v, f = st.icosphere(level, R, np.zeros(3))
    return np.asarray(v, float), np.asarray(f, int)


def run_contact(mc1, tz, pose, *extra):
    """saddle-contact's JSON result (raises on failure)."""
    p = subprocess.run([exe("saddle-contact")] + [str(x) for x in extra] + [mc1, tz, pose], capture_output=True,
                       text=True)
    if p.returncode:
        raise RuntimeError("saddle-contact failed: " + p.stderr.strip())
    return json.loads(p.stdout)


# the contact constants of data/constants.json (E MPa, nu, h mm)
E_MPA, NU, H_MM = 1.48, 0.3, 1.0
C = E_MPA * (1 - NU) / ((1 + NU) * (1 - 2 * NU) * 2 * H_MM)   # eq. 3.46


def run_simbody(mc1, tz, pose, repeat=0, E=E_MPA, nu=NU, h=H_MM):
    args = [exe("peer-simbody-contact"), mc1, tz, pose, repr(E), repr(nu), repr(h)] + ([str(repeat)] if repeat else [])
    p = subprocess.run(args, capture_output=True, text=True)
    if p.returncode:
        raise RuntimeError("peer-simbody-contact failed: " + p.stderr.strip())
    return json.loads(p.stdout)


SURFACE_STAGES = ("phantom", "ingest", "smooth", "isosurface", "correct", "laplace", "dilate", "crop")


def missing_stages():
    return [s for s in SURFACE_STAGES if not os.access(exe("saddle-" + s), os.X_OK)]


def phantom_surfaces(work, seed=1, log=print):
    """The phantom's detail surfaces through the surface stages of SPEC §3
    (box 3, isosurface, correction, 1 Laplacian iteration, dilation 1.2 mm,
    crop 4 mm), mapped to the reference pose in the true body frames of
    truth.json. Returns a dict of paths (cart_*: closed dilated surfaces,
    patch_*: cropped patches, pose: MC1 in TZ) or None with a reason."""
    miss = missing_stages()
    if miss:
        return None, "surface stages not built: " + ", ".join("saddle-" + s for s in miss)
    os.makedirs(work, exist_ok=True)
    ph = os.path.join(work, "phantom")

    def stage(verb, *args):
        p = subprocess.run([exe("saddle-" + verb)] + [str(a) for a in args], capture_output=True, text=True)
        if p.returncode:
            raise RuntimeError("saddle-%s failed (%d): %s" % (verb, p.returncode, p.stderr.strip()))

    try:
        if not os.path.exists(os.path.join(ph, "truth.json")):
            stage("phantom", "--seed", seed, ph)
        det = os.path.join(work, "detail.nii.gz")
        stage("ingest", "--bones", "tz,mc1", os.path.join(ph, "detail.nii.gz"), det)
        out = {}
        for label, bone in ((1, "tz"), (2, "mc1")):
            w = lambda name: os.path.join(work, "%s_%s" % (name, bone))  # noqa: E731
            stage("smooth", "--label", label, "--box", 3, det, w("smooth") + ".nii.gz")
            stage("isosurface", w("smooth") + ".nii.gz", w("iso") + ".ply")
            stage("correct", "--label", label, det, w("iso") + ".ply", w("corrected") + ".ply")
            stage("laplace", "--iterations", 1, w("corrected") + ".ply", w("bone") + ".ply")
            stage("dilate", "--thickness", 1.2, w("bone") + ".ply", w("cartilage") + ".ply")
        for bone, other in (("tz", "mc1"), ("mc1", "tz")):
            stage("crop", "--distance", 4, os.path.join(work, "cartilage_%s.ply" % bone),
                  os.path.join(work, "bone_%s.ply" % other), os.path.join(work, "patch_%s.ply" % bone))
    except RuntimeError as e:
        return None, str(e)
    with open(os.path.join(ph, "truth.json")) as fp:
        truth = json.load(fp)
    T = lambda k: np.array(truth[k], float)  # noqa: E731
    body = {"tz": np.linalg.inv(T("tz_frame")) @ T("pose_tz"), "mc1": np.linalg.inv(T("mc1_frame")) @ T("pose_mc1")}
    for bone in ("tz", "mc1"):
        for kind in ("cartilage", "patch"):
            v, f = st.read_ply(os.path.join(work, "%s_%s.ply" % (kind, bone)))
            A = body[bone]
            path = os.path.join(work, "%s_%s_body.ply" % (kind, bone))
            st.write_ply(path, v @ A[:3, :3].T + A[:3, 3], f)
            out["%s_%s" % ("cart" if kind == "cartilage" else "patch", bone)] = path
    out["pose"] = os.path.join(work, "pose_reference.json")
    write_pose(out["pose"], np.linalg.inv(T("tz_frame")) @ T("mc1_frame"))
    log("phantom (seed %d) cartilage surfaces at the reference pose in %s" % (seed, work))
    return out, None
