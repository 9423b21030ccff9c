#include "surf_io.h"

#include <math.h>
#include <stdint.h>
#include <string.h>

sd_status surf_read_mesh(const char *path, mesh *m, sd_error *err)
{
    memset(m, 0, sizeof *m);
    sd_status s = mesh_read(path, m, err);
    if (s)
        return s;
    if ((s = mesh_validate(m, path, err))) {
        mesh_free(m);
        return s;
    }
    if (m->nf == 0 || m->nv == 0) {
        mesh_free(m);
        return sd_fail(err, SD_EDATA, "%s: mesh is empty (no faces)", path);
    }
    return SD_OK;
}

sd_status surf_require_closed(const mesh *m, const char *path, const char *why, sd_error *err)
{
    mesh_topology t;
    sd_status s = mesh_topology_check(m, &t, err);
    if (s)
        return s;
    if (!t.closed)
        return sd_fail(err, SD_EDATA, "%s: surface is not closed (%zu boundary edges); %s", path, t.boundary_edges,
                       why);
    if (!t.manifold)
        return sd_fail(err, SD_EDATA, "%s: surface is not a 2-manifold (%zu non-manifold edges, %zu vertices); %s",
                       path, t.nonmanifold_edges, t.nonmanifold_vertices, why);
    if (!t.oriented)
        return sd_fail(err, SD_EDATA, "%s: faces are not consistently oriented; %s", path, why);
    if (!(t.volume > 0))
        return sd_fail(err, SD_EDATA, "%s: normals point inward (enclosed volume %g mm^3); %s", path, t.volume, why);
    return SD_OK;
}

sd_status surf_read_labels(const char *path, int label, volume *v, size_t *count, sd_error *err)
{
    memset(v, 0, sizeof *v);
    sd_status s = volume_read(path, v, err);
    if (s)
        return s;
    if (v->type != VOLUME_LABEL) {
        volume_free(v);
        return sd_fail(err, SD_EDATA, "%s: not a label volume (float data)", path);
    }
    if (label < 1 || label > 65535) {
        volume_free(v);
        return sd_fail(err, SD_EUSAGE, "%s: label %d out of range 1..65535", path, label);
    }
    size_t n = volume_count(v), c = 0;
    const uint16_t *d = v->data;
    for (size_t i = 0; i < n; i++)
        c += d[i] == (uint16_t)label;
    if (c == 0) {
        volume_free(v);
        return sd_fail(err, SD_EDATA, "%s: label %d is absent (no voxel)", path, label);
    }
    if (count)
        *count = c;
    return SD_OK;
}

double surf_voxel_volume(const volume *v)
{
    const double *A = v->affine;
    double det = A[0] * (A[5] * A[10] - A[6] * A[9]) - A[1] * (A[4] * A[10] - A[6] * A[8]) +
                 A[2] * (A[4] * A[9] - A[5] * A[8]);
    return fabs(det);
}

void surf_error_prefix(sd_error *err, const char *path)
{
    size_t lp = strlen(path), lm = strlen(err->msg), cap = sizeof err->msg - 1;
    if (lp + 2 >= cap)
        return;
    if (lm > cap - lp - 2)
        lm = cap - lp - 2;
    memmove(err->msg + lp + 2, err->msg, lm);
    memcpy(err->msg, path, lp);
    err->msg[lp] = ':';
    err->msg[lp + 1] = ' ';
    err->msg[lp + 2 + lm] = '\0';
}

void surf_volume_area(const mesh *m, double *volume, double *area)
{
    double V = 0, A = 0;
    for (size_t t = 0; t < m->nf; t++) {
        const double *a = m->v + 3 * (size_t)m->f[3 * t], *b = m->v + 3 * (size_t)m->f[3 * t + 1],
                     *c = m->v + 3 * (size_t)m->f[3 * t + 2];
        double ab[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, ac[3] = {c[0] - a[0], c[1] - a[1], c[2] - a[2]};
        double n[3] = {ab[1] * ac[2] - ab[2] * ac[1], ab[2] * ac[0] - ab[0] * ac[2], ab[0] * ac[1] - ab[1] * ac[0]};
        A += 0.5 * sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        V += (a[0] * (b[1] * c[2] - b[2] * c[1]) + a[1] * (b[2] * c[0] - b[0] * c[2]) +
              a[2] * (b[0] * c[1] - b[1] * c[0])) / 6.0;
    }
    *volume = V;
    *area = A;
}
