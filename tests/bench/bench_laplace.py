"""Explicit Laplacian smoothing speed (issue 3, acceptance 7: a 200k-vertex
mesh at most 50 ms per iteration, single thread).

Ours: saddle-laplace on a 200 000-vertex closed mesh (a 500 x 400 torus
grid), time per iteration = (wall(N iterations) - wall(0 iterations)) / N,
which cancels the PLY I/O and the ring building. Peer: the same update
x <- x + lambda (D^-1 A x - x) as a scipy.sparse CSR product on arrays
already in memory (the rings prebuilt as the matrix D^-1 A)."""
import os

import numpy as np
import scipy.sparse as sp

import benchlib as B

N_ITER = 100


def torus(nu=500, nw=400, R=30.0, r=10.0):
    u = 2 * np.pi * np.arange(nu) / nu
    w = 2 * np.pi * np.arange(nw) / nw
    U, W = np.meshgrid(u, w)
    v = np.stack([(R + r * np.cos(W)) * np.cos(U), (R + r * np.cos(W)) * np.sin(U), r * np.sin(W)], -1).reshape(-1, 3)
    J, I = np.meshgrid(np.arange(nw), np.arange(nu), indexing="ij")
    a = J * nu + I
    b = J * nu + (I + 1) % nu
    c = ((J + 1) % nw) * nu + I
    d = ((J + 1) % nw) * nu + (I + 1) % nu
    f = np.concatenate([np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)])
    return v, f


def write_ply(path, v, f):
    head = ("ply\nformat binary_little_endian 1.0\nelement vertex %d\nproperty double x\nproperty double y\n"
            "property double z\nelement face %d\nproperty list uchar int vertex_indices\nend_header\n"
            % (len(v), len(f)))
    faces = np.zeros(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    faces["n"] = 3
    faces["i"] = f
    with open(path, "wb") as fp:
        fp.write(head.encode())
        fp.write(np.asarray(v, "<f8").tobytes())
        fp.write(faces.tobytes())


def main():
    os.makedirs(B.TMP, exist_ok=True)
    v, f = torus()
    src = os.path.join(B.TMP, "laplace-200k.ply")
    out = os.path.join(B.TMP, "laplace-200k-out.ply")
    write_ply(src, v, f)
    t0 = B.median_command([B.exe("laplace"), "--iterations", "0", src, out])
    tn = B.median_command([B.exe("laplace"), "--iterations", str(N_ITER), src, out])
    ours_ms = max(tn - t0, 1e-9) / N_ITER * 1e3

    n = len(v)
    rows = np.concatenate([f[:, 0], f[:, 1], f[:, 2], f[:, 1], f[:, 2], f[:, 0]])
    cols = np.concatenate([f[:, 1], f[:, 2], f[:, 0], f[:, 0], f[:, 1], f[:, 2]])
    A = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    A.data[:] = 1.0
    W = sp.diags(1.0 / np.asarray(A.sum(axis=1)).ravel()) @ A
    W = W.tocsr()
    x = v.copy()

    def peer():
        y = x
        for _ in range(10):
            y = y + 1.0 * (W @ y - y)
        return y

    peer_ms = B.median_wall(peer) / 10 * 1e3
    B.record("laplace_explicit_200k_ms_per_iteration", ours_ms, "ms", peer="scipy.sparse CSR", peer_value=peer_ms)
    B.record("laplace_explicit_200k_ms_per_iteration_vs_target", ours_ms, "ms", peer="issue 3 target (50 ms)",
             peer_value=50.0)


if __name__ == "__main__":
    main()
