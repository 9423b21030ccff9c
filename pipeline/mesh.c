/* Indexed triangle meshes: storage, normals (thesis eq. 3.3-3.4), 1-rings,
 * validation and affine transforms. Topology is in mesh_topology.c, file
 * I/O in mesh_io.c. */
#include "mesh.h"

#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static void *alloc_array(size_t n, size_t elem)
{
    if (n == 0)
        n = 1;
    if (n > SIZE_MAX / elem)
        return NULL;
    return calloc(n, elem);
}

sd_status mesh_alloc(mesh *m, size_t nv, size_t nf, sd_error *err)
{
    memset(m, 0, sizeof *m);
    if (nv > SIZE_MAX / 3 || nf > SIZE_MAX / 3)
        return sd_fail(err, SD_EFAIL, "mesh: too large (%zu vertices, %zu faces)", nv, nf);
    m->v = alloc_array(3 * nv, sizeof *m->v);
    m->f = alloc_array(3 * nf, sizeof *m->f);
    if (!m->v || !m->f) {
        mesh_free(m);
        return sd_fail(err, SD_EFAIL, "mesh: out of memory (%zu vertices, %zu faces)", nv, nf);
    }
    m->nv = nv;
    m->nf = nf;
    return SD_OK;
}

void mesh_free(mesh *m)
{
    if (!m)
        return;
    free(m->v);
    free(m->f);
    free(m->vn);
    free(m->fn);
    free(m->farea);
    memset(m, 0, sizeof *m);
}

static double *dup_doubles(const double *src, size_t n, int *fail)
{
    if (!src)
        return NULL;
    double *d = alloc_array(n, sizeof *d);
    if (!d) {
        *fail = 1;
        return NULL;
    }
    if (n)
        memcpy(d, src, n * sizeof *d);
    return d;
}

sd_status mesh_copy(const mesh *src, mesh *dst, sd_error *err)
{
    sd_status s = mesh_alloc(dst, src->nv, src->nf, err);
    if (s)
        return s;
    if (src->nv)
        memcpy(dst->v, src->v, 3 * src->nv * sizeof *dst->v);
    if (src->nf)
        memcpy(dst->f, src->f, 3 * src->nf * sizeof *dst->f);
    int fail = 0;
    dst->vn = dup_doubles(src->vn, 3 * src->nv, &fail);
    dst->fn = dup_doubles(src->fn, 3 * src->nf, &fail);
    dst->farea = dup_doubles(src->farea, src->nf, &fail);
    if (fail) {
        mesh_free(dst);
        return sd_fail(err, SD_EFAIL, "mesh: out of memory");
    }
    return SD_OK;
}

/* Face normal eq. 3.3 and area. A face is degenerate when its cross product
 * is zero or lost in round-off (|e1 x e2| <= 4 eps |e1| |e2|, i.e. the sine
 * of its angle at v0 is below ~1e-15); its normal is then zero. */
static void face_normal(const mesh *m, size_t f, double n[3], double *area)
{
    const double *a = m->v + 3 * (size_t)m->f[3 * f];
    const double *b = m->v + 3 * (size_t)m->f[3 * f + 1];
    const double *c = m->v + 3 * (size_t)m->f[3 * f + 2];
    double e1[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    double e2[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
    double x[3] = {e1[1] * e2[2] - e1[2] * e2[1], e1[2] * e2[0] - e1[0] * e2[2], e1[0] * e2[1] - e1[1] * e2[0]};
    double len = sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
    double l1 = sqrt(e1[0] * e1[0] + e1[1] * e1[1] + e1[2] * e1[2]);
    double l2 = sqrt(e2[0] * e2[0] + e2[1] * e2[1] + e2[2] * e2[2]);
    *area = 0.5 * len;
    if (!(len > 4.0 * DBL_EPSILON * l1 * l2) || !isfinite(len)) {
        n[0] = n[1] = n[2] = 0.0;
        return;
    }
    n[0] = x[0] / len;
    n[1] = x[1] / len;
    n[2] = x[2] / len;
}

static sd_status check_indices(const mesh *m, sd_error *err)
{
    for (size_t i = 0; i < 3 * m->nf; i++)
        if (m->f[i] >= m->nv)
            return sd_fail(err, SD_EDATA, "mesh: face %zu has vertex index %lu out of range (%zu vertices)",
                           i / 3, (unsigned long)m->f[i], m->nv);
    return SD_OK;
}

sd_status mesh_compute_normals(mesh *m, sd_error *err)
{
    sd_status s = check_indices(m, err);
    if (s)
        return s;
    if (!m->vn)
        m->vn = alloc_array(3 * m->nv, sizeof *m->vn);
    if (!m->fn)
        m->fn = alloc_array(3 * m->nf, sizeof *m->fn);
    if (!m->farea)
        m->farea = alloc_array(m->nf, sizeof *m->farea);
    if (!m->vn || !m->fn || !m->farea)
        return sd_fail(err, SD_EFAIL, "mesh: out of memory for normals");
    memset(m->vn, 0, (m->nv ? 3 * m->nv : 1) * sizeof *m->vn);
    for (size_t f = 0; f < m->nf; f++) {
        double *n = m->fn + 3 * f;
        face_normal(m, f, n, &m->farea[f]);
        if (n[0] == 0.0 && n[1] == 0.0 && n[2] == 0.0)
            continue;
        /* eq. 3.4: each face counts once per distinct vertex */
        for (int c = 0; c < 3; c++) {
            uint32_t vi = m->f[3 * f + c];
            int seen = 0;
            for (int d = 0; d < c; d++)
                seen |= m->f[3 * f + d] == vi;
            if (seen)
                continue;
            double *vn = m->vn + 3 * (size_t)vi;
            vn[0] += n[0];
            vn[1] += n[1];
            vn[2] += n[2];
        }
    }
    /* The mean of unit vectors, normalised, equals the normalised sum. */
    for (size_t i = 0; i < m->nv; i++) {
        double *vn = m->vn + 3 * i;
        double len = sqrt(vn[0] * vn[0] + vn[1] * vn[1] + vn[2] * vn[2]);
        if (len > 1e-12) {
            vn[0] /= len;
            vn[1] /= len;
            vn[2] /= len;
        } else {
            vn[0] = vn[1] = vn[2] = 0.0;
        }
    }
    return SD_OK;
}

void mesh_rings_free(mesh_rings *r)
{
    if (!r)
        return;
    free(r->start);
    free(r->nbr);
    free(r->fstart);
    free(r->face);
    memset(r, 0, sizeof *r);
}

static int cmp_u32(const void *a, const void *b)
{
    uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
    return (x > y) - (x < y);
}

sd_status mesh_rings_build(const mesh *m, mesh_rings *r, sd_error *err)
{
    memset(r, 0, sizeof *r);
    sd_status s = check_indices(m, err);
    if (s)
        return s;
    if (m->nv >= SIZE_MAX / 2 || m->nf > SIZE_MAX / 6)
        return sd_fail(err, SD_EFAIL, "mesh: too large for rings");
    r->nv = m->nv;
    r->start = alloc_array(m->nv + 1, sizeof *r->start);
    r->fstart = alloc_array(m->nv + 1, sizeof *r->fstart);
    r->face = alloc_array(3 * m->nf, sizeof *r->face);
    size_t *fill = alloc_array(m->nv + 1, sizeof *fill);
    uint32_t *cand = alloc_array(6 * m->nf, sizeof *cand);
    if (!r->start || !r->fstart || !r->face || !fill || !cand) {
        free(fill);
        free(cand);
        mesh_rings_free(r);
        return sd_fail(err, SD_EFAIL, "mesh: out of memory for rings");
    }
    /* faces around each vertex, each face once per distinct vertex, in
     * ascending face order */
    for (size_t f = 0; f < m->nf; f++) {
        const uint32_t *t = m->f + 3 * f;
        for (int c = 0; c < 3; c++)
            if ((c < 1 || t[c] != t[0]) && (c < 2 || t[c] != t[1]))
                r->fstart[t[c] + 1]++;
    }
    for (size_t i = 0; i < m->nv; i++)
        r->fstart[i + 1] += r->fstart[i];
    memcpy(fill, r->fstart, (m->nv + 1) * sizeof *fill);
    for (size_t f = 0; f < m->nf; f++) {
        const uint32_t *t = m->f + 3 * f;
        for (int c = 0; c < 3; c++)
            if ((c < 1 || t[c] != t[0]) && (c < 2 || t[c] != t[1]))
                r->face[fill[t[c]]++] = (uint32_t)f;
    }
    /* neighbour candidates: for each face around i, its other vertices;
     * candidates are laid out in the same rows as faces (2 per face) */
    for (size_t i = 0; i < m->nv; i++) {
        size_t n = 0, base = 2 * r->fstart[i];
        for (size_t q = r->fstart[i]; q < r->fstart[i + 1]; q++) {
            const uint32_t *t = m->f + 3 * (size_t)r->face[q];
            for (int c = 0; c < 3; c++)
                if (t[c] != i)
                    cand[base + n++] = t[c];
        }
        qsort(cand + base, n, sizeof *cand, cmp_u32);
        size_t u = 0;
        for (size_t q = 0; q < n; q++)
            if (u == 0 || cand[base + q] != cand[base + u - 1])
                cand[base + u++] = cand[base + q];
        fill[i] = u;
    }
    r->start[0] = 0;
    for (size_t i = 0; i < m->nv; i++)
        r->start[i + 1] = r->start[i] + fill[i];
    r->nbr = alloc_array(r->start[m->nv], sizeof *r->nbr);
    if (!r->nbr) {
        free(fill);
        free(cand);
        mesh_rings_free(r);
        return sd_fail(err, SD_EFAIL, "mesh: out of memory for rings");
    }
    for (size_t i = 0; i < m->nv; i++)
        if (fill[i])
            memcpy(r->nbr + r->start[i], cand + 2 * r->fstart[i], fill[i] * sizeof *r->nbr);
    free(fill);
    free(cand);
    return SD_OK;
}

sd_status mesh_validate(const mesh *m, const char *name, sd_error *err)
{
    if (!name)
        name = "mesh";
    if ((m->nv && !m->v) || (m->nf && !m->f))
        return sd_fail(err, SD_EDATA, "%s: mesh has no data", name);
    if (m->nv > (size_t)UINT32_MAX + 1)
        return sd_fail(err, SD_EDATA, "%s: too many vertices (%zu)", name, m->nv);
    for (size_t i = 0; i < m->nv; i++) {
        const double *p = m->v + 3 * i;
        if (!isfinite(p[0]) || !isfinite(p[1]) || !isfinite(p[2]))
            return sd_fail(err, SD_EDATA, "%s: vertex %zu has a non-finite coordinate", name, i);
    }
    for (size_t f = 0; f < m->nf; f++) {
        const uint32_t *t = m->f + 3 * f;
        for (int c = 0; c < 3; c++)
            if (t[c] >= m->nv)
                return sd_fail(err, SD_EDATA, "%s: face %zu has vertex index %lu out of range (%zu vertices)",
                               name, f, (unsigned long)t[c], m->nv);
        if (t[0] == t[1] || t[1] == t[2] || t[0] == t[2])
            return sd_fail(err, SD_EDATA, "%s: face %zu repeats a vertex (%lu %lu %lu)", name, f,
                           (unsigned long)t[0], (unsigned long)t[1], (unsigned long)t[2]);
    }
    return SD_OK;
}

sd_status mesh_transform(mesh *m, const double xf[16], sd_error *err)
{
    for (int i = 0; i < 16; i++)
        if (!isfinite(xf[i]))
            return sd_fail(err, SD_EDATA, "mesh: transform has a non-finite element");
    if (xf[12] != 0.0 || xf[13] != 0.0 || xf[14] != 0.0 || xf[15] != 1.0)
        return sd_fail(err, SD_EDATA, "mesh: transform is not affine (last row %g %g %g %g)", xf[12], xf[13],
                       xf[14], xf[15]);
    double det = xf[0] * (xf[5] * xf[10] - xf[6] * xf[9]) - xf[1] * (xf[4] * xf[10] - xf[6] * xf[8]) +
                 xf[2] * (xf[4] * xf[9] - xf[5] * xf[8]);
    if (!(fabs(det) > 0.0) || !isfinite(det))
        return sd_fail(err, SD_EDATA, "mesh: transform is singular");
    for (size_t i = 0; i < m->nv; i++) {
        double *p = m->v + 3 * i;
        double x = p[0], y = p[1], z = p[2];
        p[0] = xf[0] * x + xf[1] * y + xf[2] * z + xf[3];
        p[1] = xf[4] * x + xf[5] * y + xf[6] * z + xf[7];
        p[2] = xf[8] * x + xf[9] * y + xf[10] * z + xf[11];
    }
    /* A reflection turns the surface inside out; swap two corners of every
     * face so the winding stays counter-clockwise seen from outside. */
    if (det < 0.0)
        for (size_t f = 0; f < m->nf; f++) {
            uint32_t t = m->f[3 * f + 1];
            m->f[3 * f + 1] = m->f[3 * f + 2];
            m->f[3 * f + 2] = t;
        }
    if (m->vn || m->fn || m->farea)
        return mesh_compute_normals(m, err);
    return SD_OK;
}
