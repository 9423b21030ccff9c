/* Voxelisation of closed meshes (see voxelize.h for the method). */
#include "voxelize.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "geom.h"
#include "jsonio.h"

__extension__ typedef __int128 i128;

/* vertex positions in index space are quantised to 1/QSCALE voxel */
#define QSCALE 1048576.0                /* 2^20 */
#define QMAX_INDEX 1099511627776.0      /* 2^40 voxels: |Q| <= 2^60, products < 2^123 */

sd_status voxelize_check_mesh(const mesh *m, const char *name, mesh_topology *t, sd_error *err)
{
    mesh_topology tt;
    if (!t)
        t = &tt;
    sd_status s = mesh_validate(m, name, err);
    if (s)
        return s;
    if (m->nf == 0)
        return sd_fail(err, SD_EDATA, "%s: has no faces", name);
    s = mesh_topology_check(m, t, err);
    if (s)
        return s;
    if (t->boundary_edges)
        return sd_fail(err, SD_EDATA, "%s: not closed (%zu boundary edges)", name, t->boundary_edges);
    if (t->nonmanifold_edges)
        return sd_fail(err, SD_EDATA, "%s: not manifold (%zu edges in more than two faces)", name,
                       t->nonmanifold_edges);
    if (t->nonmanifold_vertices)
        return sd_fail(err, SD_EDATA, "%s: not manifold (%zu vertices whose faces do not form a single fan)", name,
                       t->nonmanifold_vertices);
    if (!t->oriented)
        return sd_fail(err, SD_EDATA, "%s: not consistently oriented (some edge is used twice in one direction)",
                       name);
    return SD_OK;
}

sd_status voxelize_read_motion(const char *path, double m[16], sd_error *err)
{
    json_t *root;
    sd_status s = jsonio_read(path, &root, err);
    if (s)
        return s;
    s = jsonio_matrix4(root, "matrix", m, path, err);
    json_decref(root);
    if (s)
        return s;
    double e = xform_rigid_error(xform_from_array(m));
    if (!(e <= VOXELIZE_RIGID_TOL))
        return sd_fail(err, SD_EDATA, "%s: \"matrix\" is not a rigid motion (deviation %.3g > %g)", path, e,
                       VOXELIZE_RIGID_TOL);
    return SD_OK;
}

sd_status voxelize_grid_from_json(const json_t *root, const char *where, size_t dim[3], double affine[16],
                                  sd_error *err)
{
    sd_status s = jsonio_matrix4(root, "affine", affine, where, err);
    if (s)
        return s;
    if (affine[12] != 0.0 || affine[13] != 0.0 || affine[14] != 0.0 || affine[15] != 1.0)
        return sd_fail(err, SD_EDATA, "%s: \"affine\" last row is not 0 0 0 1", where);
    double det = affine[0] * (affine[5] * affine[10] - affine[6] * affine[9]) -
                 affine[1] * (affine[4] * affine[10] - affine[6] * affine[8]) +
                 affine[2] * (affine[4] * affine[9] - affine[5] * affine[8]);
    if (!(fabs(det) > 1e-12))
        return sd_fail(err, SD_EDATA, "%s: \"affine\" is singular", where);
    double d[3];
    s = jsonio_vector(json_object_get(root, "dim"), d, 3, "\"dim\"", where, err);
    if (s)
        return s;
    double total = 1.0;
    for (int a = 0; a < 3; a++) {
        if (!(d[a] >= 1.0 && d[a] <= 1e6) || d[a] != floor(d[a]))
            return sd_fail(err, SD_EDATA, "%s: \"dim\" must be three positive integers", where);
        dim[a] = (size_t)d[a];
        total *= d[a];
    }
    if (total > 2147483648.0)
        return sd_fail(err, SD_EDATA, "%s: grid of %.0f voxels is too large (at most 2^31)", where, total);
    return SD_OK;
}

static void apply_xf(const double xf[16], const double p[3], double out[3])
{
    for (int r = 0; r < 3; r++)
        out[r] = xf[4 * r] * p[0] + xf[4 * r + 1] * p[1] + xf[4 * r + 2] * p[2] + xf[4 * r + 3];
}

void voxelize_bounds(const voxelize_item *items, size_t n, double lo[3], double hi[3])
{
    int first = 1;
    for (int a = 0; a < 3; a++)
        lo[a] = hi[a] = 0.0;
    for (size_t it = 0; it < n; it++) {
        const mesh *m = items[it].mesh;
        for (size_t i = 0; i < m->nv; i++) {
            double p[3];
            if (items[it].has_motion)
                apply_xf(items[it].motion, m->v + 3 * i, p);
            else
                memcpy(p, m->v + 3 * i, sizeof p);
            for (int a = 0; a < 3; a++) {
                if (first || p[a] < lo[a])
                    lo[a] = p[a];
                if (first || p[a] > hi[a])
                    hi[a] = p[a];
            }
            first = 0;
        }
    }
}

sd_status voxelize_grid_box(const double lo[3], const double hi[3], const double vox[3], size_t dim[3],
                            double affine[16], sd_error *err)
{
    double total = 1.0;
    for (int a = 0; a < 3; a++) {
        if (!(vox[a] > 0.0) || !isfinite(vox[a]))
            return sd_fail(err, SD_EUSAGE, "voxel size must be positive");
        if (!(hi[a] > lo[a]) || !isfinite(lo[a]) || !isfinite(hi[a]))
            return sd_fail(err, SD_EUSAGE, "field of view is empty along axis %d", a);
        double n = ceil((hi[a] - lo[a]) / vox[a] - 1e-9);
        if (n < 1.0)
            n = 1.0;
        if (n > 1e6)
            return sd_fail(err, SD_EUSAGE, "grid of %.0f voxels along axis %d is too large", n, a);
        dim[a] = (size_t)n;
        total *= n;
    }
    if (total > 2147483648.0)
        return sd_fail(err, SD_EUSAGE, "grid of %.0f voxels is too large (at most 2^31)", total);
    memset(affine, 0, 16 * sizeof *affine);
    for (int a = 0; a < 3; a++) {
        affine[5 * a] = vox[a];
        affine[4 * a + 3] = lo[a] + 0.5 * vox[a];
    }
    affine[15] = 1.0;
    return SD_OK;
}

/* ------------------------------------------------------------------ */

/* Sign of orient(a, b, p) = (b - a) x (p - a) in the (y, z) plane, for p
 * displaced by (eps, eps^2) (simulation of simplicity): never 0 unless
 * a == b. *val receives the unperturbed value. */
static int orient_sos(int64_t ay, int64_t az, int64_t by, int64_t bz, int64_t py, int64_t pz, i128 *val)
{
    i128 e = (i128)(by - ay) * (i128)(pz - az) - (i128)(bz - az) * (i128)(py - ay);
    *val = e;
    if (e != 0)
        return e > 0 ? 1 : -1;
    if (bz != az)
        return bz > az ? -1 : 1;
    return (by > ay) - (by < ay);
}

/* Samples s in [0, n N) whose position (s + 1/2)/N - 1/2 lies in [lo, hi]. */
static int sample_range(double lo, double hi, size_t n, int N, int pad, int64_t *s0, int64_t *s1)
{
    double a = ceil((lo + 0.5) * N - 0.5) - pad, b = floor((hi + 0.5) * N - 0.5) + pad;
    double max = (double)n * N - 1.0;
    if (a < 0.0)
        a = 0.0;
    if (b > max)
        b = max;
    if (!(a <= b))
        return 0;
    *s0 = (int64_t)a;
    *s1 = (int64_t)b;
    return 1;
}

static double sample_pos(int64_t s, int N)
{
    return ((double)s + 0.5) / N - 0.5;
}

typedef struct {
    uint32_t face;
    int64_t k0, k1, j0, j1;
    int dsign;  /* sign of the projected orientation */
} tri_span;

/* Label the voxels inside one mesh given in index space (q: 3 nv). */
static sd_status scan_mesh(const double *q, size_t nv, const uint32_t *f, size_t nf, const size_t dim[3], int N,
                           uint16_t *data, uint16_t label, size_t *inside, size_t *overwritten, const char *name,
                           sd_error *err)
{
    *inside = *overwritten = 0;
    double lo[3], hi[3];
    for (int a = 0; a < 3; a++) {
        lo[a] = INFINITY;
        hi[a] = -INFINITY;
    }
    for (size_t i = 0; i < nv; i++)
        for (int a = 0; a < 3; a++) {
            double x = q[3 * i + a];
            if (!(fabs(x) <= QMAX_INDEX))
                return sd_fail(err, SD_EDATA, "%s: lies too far outside the grid", name);
            if (x < lo[a])
                lo[a] = x;
            if (x > hi[a])
                hi[a] = x;
        }
    int64_t si0, si1, sj0, sj1, sk0, sk1;
    if (!sample_range(lo[0], hi[0], dim[0], N, 0, &si0, &si1) ||
        !sample_range(lo[1], hi[1], dim[1], N, 0, &sj0, &sj1) || !sample_range(lo[2], hi[2], dim[2], N, 0, &sk0, &sk1))
        return SD_OK; /* the mesh misses every sample */

    size_t nj = (size_t)(sj1 - sj0 + 1), nk = (size_t)(sk1 - sk0 + 1), row = (size_t)(si1 - si0 + 2);
    int64_t vi0 = si0 / N, vi1 = si1 / N, vj0 = sj0 / N, vj1 = sj1 / N;
    size_t vw = (size_t)(vi1 - vi0 + 1), vh = (size_t)(vj1 - vj0 + 1);
    if (nj > SIZE_MAX / row)
        return sd_fail(err, SD_EFAIL, "%s: grid too large", name);

    int64_t *Y = malloc((nv ? nv : 1) * sizeof *Y), *Z = malloc((nv ? nv : 1) * sizeof *Z);
    int64_t *PJ = malloc(nj * sizeof *PJ), *PK = malloc(nk * sizeof *PK);
    tri_span *span = malloc((nf ? nf : 1) * sizeof *span);
    size_t *bucket = calloc(nk + 1, sizeof *bucket);
    uint32_t *order = malloc((nf ? nf : 1) * sizeof *order);
    uint32_t *active = malloc((nf ? nf : 1) * sizeof *active);
    int32_t *diff = malloc(nj * row * sizeof *diff);
    uint32_t *count = malloc(vw * vh * sizeof *count);
    sd_status s = SD_OK;
    if (!Y || !Z || !PJ || !PK || !span || !bucket || !order || !active || !diff || !count) {
        s = sd_fail(err, SD_EFAIL, "%s: out of memory for voxelisation", name);
        goto done;
    }
    for (size_t i = 0; i < nv; i++) {
        Y[i] = llround(q[3 * i + 1] * QSCALE);
        Z[i] = llround(q[3 * i + 2] * QSCALE);
    }
    for (size_t j = 0; j < nj; j++)
        PJ[j] = llround(sample_pos(sj0 + (int64_t)j, N) * QSCALE);
    for (size_t k = 0; k < nk; k++)
        PK[k] = llround(sample_pos(sk0 + (int64_t)k, N) * QSCALE);

    /* spans of sample lines each triangle can meet, bucketed by first k */
    size_t nt = 0;
    for (size_t t = 0; t < nf; t++) {
        const uint32_t *c = f + 3 * t;
        i128 d;
        orient_sos(Y[c[0]], Z[c[0]], Y[c[1]], Z[c[1]], Y[c[2]], Z[c[2]], &d);
        if (d == 0)
            continue; /* edge-on in projection: no line meets it under the perturbation */
        double ylo = fmin(q[3 * c[0] + 1], fmin(q[3 * c[1] + 1], q[3 * c[2] + 1]));
        double yhi = fmax(q[3 * c[0] + 1], fmax(q[3 * c[1] + 1], q[3 * c[2] + 1]));
        double zlo = fmin(q[3 * c[0] + 2], fmin(q[3 * c[1] + 2], q[3 * c[2] + 2]));
        double zhi = fmax(q[3 * c[0] + 2], fmax(q[3 * c[1] + 2], q[3 * c[2] + 2]));
        int64_t j0, j1, k0, k1;
        if (!sample_range(ylo, yhi, dim[1], N, 1, &j0, &j1) || !sample_range(zlo, zhi, dim[2], N, 1, &k0, &k1))
            continue;
        if (j0 < sj0)
            j0 = sj0;
        if (j1 > sj1)
            j1 = sj1;
        if (k0 < sk0)
            k0 = sk0;
        if (k1 > sk1)
            k1 = sk1;
        if (j0 > j1 || k0 > k1)
            continue;
        span[t].face = (uint32_t)t;
        span[t].k0 = k0;
        span[t].k1 = k1;
        span[t].j0 = j0;
        span[t].j1 = j1;
        span[t].dsign = d > 0 ? 1 : -1;
        bucket[(size_t)(k0 - sk0) + 1]++;
        order[nt++] = (uint32_t)t; /* temporarily: the usable faces */
    }
    for (size_t k = 0; k < nk; k++)
        bucket[k + 1] += bucket[k];
    {
        /* counting sort of the usable faces by first k line */
        size_t *fill = malloc((nk + 1) * sizeof *fill);
        if (!fill) {
            s = sd_fail(err, SD_EFAIL, "%s: out of memory for voxelisation", name);
            goto done;
        }
        memcpy(fill, bucket, (nk + 1) * sizeof *fill);
        for (size_t u = 0; u < nt; u++) {
            uint32_t t = order[u];
            active[fill[(size_t)(span[t].k0 - sk0)]++] = t; /* active is free until the scan */
        }
        memcpy(order, active, nt * sizeof *order);
        free(fill);
    }

    size_t nactive = 0, next = 0, samples = (size_t)N * N * N;
    int64_t vk0 = sk0 / N, vk1 = sk1 / N;
    for (int64_t vk = vk0; vk <= vk1; vk++) {
        memset(count, 0, vw * vh * sizeof *count);
        int64_t ka = vk * N > sk0 ? vk * N : sk0, kb = vk * N + N - 1 < sk1 ? vk * N + N - 1 : sk1;
        for (int64_t kk = ka; kk <= kb; kk++) {
            size_t kr = (size_t)(kk - sk0);
            /* update the active triangles */
            size_t w = 0;
            for (size_t a = 0; a < nactive; a++)
                if (span[active[a]].k1 >= kk)
                    active[w++] = active[a];
            nactive = w;
            while (next < bucket[kr + 1])
                active[nactive++] = order[next++];
            memset(diff, 0, nj * row * sizeof *diff);
            int64_t pz = PK[kr];
            for (size_t a = 0; a < nactive; a++) {
                const tri_span *sp = &span[active[a]];
                const uint32_t *c = f + 3 * (size_t)sp->face;
                int64_t ay = Y[c[0]], az = Z[c[0]], by = Y[c[1]], bz = Z[c[1]], cy = Y[c[2]], cz = Z[c[2]];
                for (int64_t jj = sp->j0; jj <= sp->j1; jj++) {
                    int64_t py = PJ[jj - sj0];
                    i128 e0, e1, e2;
                    if (orient_sos(by, bz, cy, cz, py, pz, &e0) != sp->dsign)
                        continue;
                    if (orient_sos(cy, cz, ay, az, py, pz, &e1) != sp->dsign)
                        continue;
                    if (orient_sos(ay, az, by, bz, py, pz, &e2) != sp->dsign)
                        continue;
                    double w0 = (double)e0, w1 = (double)e1, w2 = (double)e2, ws = w0 + w1 + w2;
                    double x = (w0 * q[3 * c[0]] + w1 * q[3 * c[1]] + w2 * q[3 * c[2]]) / ws;
                    double fs = floor((x + 0.5) * N - 0.5) + 1.0;
                    int64_t sidx = fs < (double)si0 ? si0 : fs > (double)(si1 + 1) ? si1 + 1 : (int64_t)fs;
                    /* entering (normal against +i) counts +1 */
                    diff[(size_t)(jj - sj0) * row + (size_t)(sidx - si0)] -= sp->dsign;
                }
            }
            for (size_t jr = 0; jr < nj; jr++) {
                const int32_t *d = diff + jr * row;
                uint32_t *crow = count + (size_t)((sj0 + (int64_t)jr) / N - vj0) * vw;
                int32_t wnd = 0;
                for (size_t ir = 0; ir + 1 < row; ir++) {
                    wnd += d[ir];
                    if (wnd)
                        crow[(size_t)((si0 + (int64_t)ir) / N - vi0)]++;
                }
            }
        }
        for (int64_t vj = vj0; vj <= vj1; vj++)
            for (int64_t vi = vi0; vi <= vi1; vi++) {
                if (2 * (size_t)count[(size_t)(vj - vj0) * vw + (size_t)(vi - vi0)] < samples)
                    continue;
                size_t idx = (size_t)vi + dim[0] * ((size_t)vj + dim[1] * (size_t)vk);
                if (data[idx] != 0 && data[idx] != label)
                    (*overwritten)++;
                data[idx] = label;
                (*inside)++;
            }
    }

done:
    free(Y);
    free(Z);
    free(PJ);
    free(PK);
    free(span);
    free(bucket);
    free(order);
    free(active);
    free(diff);
    free(count);
    return s;
}

sd_status voxelize_run(const voxelize_item *items, size_t n, int supersample, volume *out, voxelize_stats *stats,
                       size_t *overlap, sd_error *err)
{
    if (overlap)
        *overlap = 0;
    if (out->type != VOLUME_LABEL || !out->data)
        return sd_fail(err, SD_EFAIL, "voxelize: output is not a label volume");
    if (supersample < 1 || supersample > VOXELIZE_MAX_SUPERSAMPLE)
        return sd_fail(err, SD_EUSAGE, "supersample must be 1 .. %d", VOXELIZE_MAX_SUPERSAMPLE);
    for (size_t it = 0; it < n; it++) {
        const voxelize_item *item = &items[it];
        const char *name = item->name ? item->name : "mesh";
        if (item->label < 1 || item->label > 65535)
            return sd_fail(err, SD_EUSAGE, "%s: label %d is not in 1 .. 65535", name, item->label);
        mesh_topology t;
        sd_status s = voxelize_check_mesh(item->mesh, name, &t, err);
        if (s)
            return s;
        if (item->has_motion) {
            double e = xform_rigid_error(xform_from_array(item->motion));
            if (!(e <= VOXELIZE_RIGID_TOL))
                return sd_fail(err, SD_EDATA, "%s: motion is not rigid (deviation %.3g)", name, e);
        }
        const mesh *m = item->mesh;
        double *q = malloc((m->nv ? 3 * m->nv : 1) * sizeof *q);
        if (!q)
            return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
        for (size_t i = 0; i < m->nv; i++) {
            double p[3];
            if (item->has_motion)
                apply_xf(item->motion, m->v + 3 * i, p);
            else
                memcpy(p, m->v + 3 * i, sizeof p);
            volume_from_mm(out, p, q + 3 * i);
        }
        size_t inside, over;
        s = scan_mesh(q, m->nv, m->f, m->nf, out->dim, supersample, out->data, (uint16_t)item->label, &inside, &over,
                      name, err);
        free(q);
        if (s)
            return s;
        if (stats) {
            stats[it].mesh_volume = t.volume;
            stats[it].mesh_area = t.area;
            stats[it].inside = inside;
            stats[it].overwritten = over;
        }
        if (overlap)
            *overlap += over;
    }
    return SD_OK;
}
