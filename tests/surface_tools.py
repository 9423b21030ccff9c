"""Helpers for the surface-stage tests (test_correction.py,
test_surface_stages.py): PLY in the pipeline's format, icospheres, vertex
normals (eq. 3.4), boundary voxels and the accuracy D of SPEC §3 step 5
written independently of the C code, and running stages."""
import os
import struct
import subprocess

import numpy as np

BIN = os.environ.get("SADDLE_BIN", "build/bin")


def exe(verb):
    return os.path.join(BIN, "saddle-" + verb)


def run(verb, *args):
    """Run saddle-<verb> with args; returns the CompletedProcess (text)."""
    return subprocess.run([exe(verb)] + [str(a) for a in args], capture_output=True, text=True)


def write_ply(path, v, f):
    """Binary little-endian PLY: double x y z, uchar/int faces."""
    v = np.asarray(v, dtype="<f8")
    f = np.asarray(f, dtype="<i4")
    head = ("ply\nformat binary_little_endian 1.0\nelement vertex %d\n"
            "property double x\nproperty double y\nproperty double z\n"
            "element face %d\nproperty list uchar int vertex_indices\nend_header\n" % (len(v), len(f)))
    faces = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    faces["n"] = 3
    faces["i"] = f
    with open(path, "wb") as fp:
        fp.write(head.encode())
        fp.write(v.tobytes())
        fp.write(faces.tobytes())


def write_ply_ascii(path, v, f):
    with open(path, "w") as fp:
        fp.write("ply\nformat ascii 1.0\nelement vertex %d\nproperty double x\nproperty double y\n"
                 "property double z\nelement face %d\nproperty list uchar int vertex_indices\nend_header\n"
                 % (len(v), len(f)))
        for p in v:
            fp.write("%r %r %r\n" % tuple(float(x) for x in p))
        for t in f:
            fp.write("3 %d %d %d\n" % tuple(int(x) for x in t))


_PLY_TYPES = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "<i2", "int16": "<i2",
              "ushort": "<u2", "uint16": "<u2", "int": "<i4", "int32": "<i4", "uint": "<u4", "uint32": "<u4",
              "float": "<f4", "float32": "<f4", "double": "<f8", "float64": "<f8"}


def read_ply(path):
    """Read a binary little-endian triangle PLY (what mesh_write writes)."""
    with open(path, "rb") as fp:
        data = fp.read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    lines = data[:end].decode().split("\n")
    assert "format binary_little_endian 1.0" in lines, "not a binary little-endian PLY"
    elements = []
    for ln in lines:
        w = ln.split()
        if not w:
            continue
        if w[0] == "element":
            elements.append([w[1], int(w[2]), []])
        elif w[0] == "property":
            elements[-1][2].append(w[1:])
    off = end
    v = f = None
    for name, count, props in elements:
        if name == "vertex":
            dt = np.dtype([(p[1], _PLY_TYPES[p[0]]) for p in props])
            arr = np.frombuffer(data, dtype=dt, count=count, offset=off)
            off += dt.itemsize * count
            v = np.stack([arr["x"], arr["y"], arr["z"]], axis=1).astype(float)
        elif name == "face":
            p = props[0]
            assert p[0] == "list" and len(props) == 1
            dt = np.dtype([("n", _PLY_TYPES[p[1]]), ("i", _PLY_TYPES[p[2]], (3,))])
            arr = np.frombuffer(data, dtype=dt, count=count, offset=off)
            assert (arr["n"] == 3).all()
            off += dt.itemsize * count
            f = arr["i"].astype(np.int64)
        else:
            raise ValueError("unexpected element " + name)
    return v, f


def icosphere(level, r=1.0, centre=(0, 0, 0)):
    p = (1 + 5 ** 0.5) / 2
    v = [(-1, p, 0), (1, p, 0), (-1, -p, 0), (1, -p, 0), (0, -1, p), (0, 1, p),
         (0, -1, -p), (0, 1, -p), (p, 0, -1), (p, 0, 1), (-p, 0, -1), (-p, 0, 1)]
    f = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4),
         (11, 10, 2), (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8),
         (3, 8, 9), (4, 9, 5), (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    v = [np.array(x, float) / np.linalg.norm(x) for x in v]
    for _ in range(level):
        mid = {}
        nf = []

        def m(a, b):
            key = (min(a, b), max(a, b))
            if key not in mid:
                x = v[a] + v[b]
                v.append(x / np.linalg.norm(x))
                mid[key] = len(v) - 1
            return mid[key]

        for a, b, c in f:
            ab, bc, ca = m(a, b), m(b, c), m(c, a)
            nf += [(a, ab, ca), (b, bc, ab), (c, ca, bc), (ab, bc, ca)]
        f = nf
    return np.array(v) * r + np.asarray(centre, float), np.array(f, dtype=np.int64)


def vertex_normals(v, f):
    """Eq. 3.4: normalised mean of the unit normals of the faces around each vertex."""
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    ln = np.linalg.norm(fn, axis=1)
    fn = np.where(ln[:, None] > 0, fn / np.where(ln > 0, ln, 1)[:, None], 0)
    vn = np.zeros_like(v)
    for k in range(3):
        np.add.at(vn, f[:, k], fn)
    ln = np.linalg.norm(vn, axis=1)
    return np.where(ln[:, None] > 1e-12, vn / np.where(ln > 0, ln, 1)[:, None], 0)


def enclosed_volume(v, f):
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def boundary_points(labels, label, affine, reference="faces"):
    """SPEC §3 step 5: first and last voxel of the label on every grid line
    along each index axis; reference point the outer face (centre +- half a
    voxel along the line's axis) or, for "centres", the set of those voxels'
    centres. Returns points in mm (n x 3)."""
    m = labels == label
    idx = []
    for a in range(3):
        mm = np.moveaxis(m, a, -1)              # lines along the last axis
        any_ = mm.any(axis=-1)
        first = np.argmax(mm, axis=-1)
        last = mm.shape[-1] - 1 - np.argmax(mm[..., ::-1], axis=-1)
        others = np.nonzero(any_)
        for t, side in ((first, -0.5), (last, 0.5)):
            pts = np.zeros((len(others[0]), 3))
            oax = [x for x in range(3) if x != a]
            pts[:, oax[0]] = others[0]
            pts[:, oax[1]] = others[1]
            pts[:, a] = t[others]
            if reference == "faces":
                pts[:, a] += side
            idx.append(pts)
    idx = np.concatenate(idx)
    if reference != "faces":
        idx = np.unique(idx, axis=0)
    return idx @ affine[:3, :3].T + affine[:3, 3]


def accuracy(v, f, pts):
    """D = (v_p - p) . n_p with v_p the nearest vertex (eq. 3.11)."""
    from scipy.spatial import cKDTree
    vn = vertex_normals(v, f)
    _, near = cKDTree(v).query(pts)
    D = np.einsum("ij,ij->i", v[near] - pts, vn[near])
    return D, near


def edge_mean_curvature(v, f):
    """Mean curvature of a closed, outward-oriented triangle mesh from its
    edges, written independently of quality.c: edge e with signed dihedral
    angle theta_e (> 0 convex) carries theta_e |e| / 2, half to each end;
    H_i = sum theta_e |e| / (4 A_i) with A_i a third of the area of the faces
    at v_i, negative where convex. Returns (H, A)."""
    fn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    area = 0.5 * np.linalg.norm(fn, axis=1)
    fn = fn / (2 * area)[:, None]
    va = np.zeros(len(v))
    for k in range(3):
        np.add.at(va, f[:, k], area / 3)
    # directed edges u -> w of each face; the twin of u -> w is w -> u
    u = f.reshape(-1)
    w = f[:, [1, 2, 0]].reshape(-1)
    face = np.repeat(np.arange(len(f)), 3)
    key = {(a, b): t for a, b, t in zip(u.tolist(), w.tolist(), face.tolist())}
    H = np.zeros(len(v))
    for (a, b), t1 in key.items():
        if a > b:
            continue
        t2 = key[(b, a)]
        e = v[b] - v[a]
        ln = np.linalg.norm(e)
        s = np.dot(np.cross(fn[t1], fn[t2]), e / ln)
        th = np.arctan2(s, np.dot(fn[t1], fn[t2]))
        H[a] += th * ln / 4
        H[b] += th * ln / 4
    return -H / va, va
