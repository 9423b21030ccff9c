/* Volume operations that do not touch files: allocation, index <-> mm,
 * label extraction, largest connected component, padding, mirroring. */
#include "volume.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

/* The largest volume we handle: 2^31 voxels (so a voxel index fits in
 * uint32_t and the data of a label volume in 4 GiB). */
#define VOLUME_MAX_VOXELS ((size_t)1 << 31)

static size_t element_size(volume_type type)
{
    return type == VOLUME_FLOAT ? sizeof(float) : sizeof(uint16_t);
}

static void column_norms(const double a[16], double out[3])
{
    for (int c = 0; c < 3; c++)
        out[c] = sqrt(a[c] * a[c] + a[4 + c] * a[4 + c] + a[8 + c] * a[8 + c]);
}

size_t volume_count(const volume *v)
{
    return v->dim[0] * v->dim[1] * v->dim[2];
}

sd_status volume_create(volume *v, const size_t dim[3], volume_type type, const double affine[16], sd_error *err)
{
    memset(v, 0, sizeof *v);
    if (type != VOLUME_LABEL && type != VOLUME_FLOAT)
        return sd_fail(err, SD_EFAIL, "volume: unknown volume type %d", (int)type);
    size_t n = 1;
    for (int a = 0; a < 3; a++) {
        if (dim[a] == 0 || dim[a] > VOLUME_MAX_VOXELS || n > VOLUME_MAX_VOXELS / dim[a])
            return sd_fail(err, SD_EDATA, "volume: invalid size %zu x %zu x %zu (each > 0, at most 2^31 voxels)",
                           dim[0], dim[1], dim[2]);
        n *= dim[a];
    }
    void *data = calloc(n, element_size(type));
    if (!data)
        return sd_fail(err, SD_EFAIL, "volume: out of memory for %zu x %zu x %zu voxels", dim[0], dim[1], dim[2]);
    for (int a = 0; a < 3; a++)
        v->dim[a] = dim[a];
    if (affine) {
        memcpy(v->affine, affine, sizeof v->affine);
    } else {
        for (int r = 0; r < 4; r++)
            for (int c = 0; c < 4; c++)
                v->affine[4 * r + c] = r == c ? 1.0 : 0.0;
    }
    column_norms(v->affine, v->voxel);
    v->type = type;
    v->data = data;
    return SD_OK;
}

void volume_free(volume *v)
{
    if (!v)
        return;
    free(v->data);
    memset(v, 0, sizeof *v);
}

void volume_to_mm(const volume *v, double i, double j, double k, double out[3])
{
    const double *a = v->affine;
    for (int r = 0; r < 3; r++)
        out[r] = a[4 * r] * i + a[4 * r + 1] * j + a[4 * r + 2] * k + a[4 * r + 3];
}

void volume_from_mm(const volume *v, const double p[3], double out[3])
{
    const double *a = v->affine;
    double m00 = a[0], m01 = a[1], m02 = a[2];
    double m10 = a[4], m11 = a[5], m12 = a[6];
    double m20 = a[8], m21 = a[9], m22 = a[10];
    double c00 = m11 * m22 - m12 * m21, c01 = m02 * m21 - m01 * m22, c02 = m01 * m12 - m02 * m11;
    double c10 = m12 * m20 - m10 * m22, c11 = m00 * m22 - m02 * m20, c12 = m02 * m10 - m00 * m12;
    double c20 = m10 * m21 - m11 * m20, c21 = m01 * m20 - m00 * m21, c22 = m00 * m11 - m01 * m10;
    double det = m00 * c00 + m01 * c10 + m02 * c20;
    double d[3] = {p[0] - a[3], p[1] - a[7], p[2] - a[11]};
    if (det == 0.0) {
        out[0] = out[1] = out[2] = NAN;
        return;
    }
    out[0] = (c00 * d[0] + c01 * d[1] + c02 * d[2]) / det;
    out[1] = (c10 * d[0] + c11 * d[1] + c12 * d[2]) / det;
    out[2] = (c20 * d[0] + c21 * d[1] + c22 * d[2]) / det;
}

sd_status volume_extract_label(const volume *v, int label, volume *out, sd_error *err)
{
    sd_status s = volume_create(out, v->dim, VOLUME_LABEL, v->affine, err);
    if (s)
        return s;
    size_t n = volume_count(v);
    uint16_t *o = out->data;
    if (v->type == VOLUME_LABEL) {
        const uint16_t *d = v->data;
        if (label >= 0 && label <= 65535)
            for (size_t i = 0; i < n; i++)
                o[i] = d[i] == (uint16_t)label;
    } else {
        const float *d = v->data;
        for (size_t i = 0; i < n; i++)
            o[i] = d[i] == (float)label;
    }
    return SD_OK;
}

/* Breadth-first flood fill over the 6-neighbourhood with an explicit queue.
 * Marks every voxel of value `label` connected to seed in `seen` (a bit set)
 * and returns the component's size, or (size_t)-1 when out of memory. */
typedef struct {
    uint32_t *q;
    size_t cap;
} lcc_queue;

static int queue_reserve(lcc_queue *qu, size_t need)
{
    if (need <= qu->cap)
        return 0;
    size_t cap = qu->cap ? qu->cap : 1024;
    while (cap < need)
        cap *= 2;
    uint32_t *q = realloc(qu->q, cap * sizeof *q);
    if (!q)
        return -1;
    qu->q = q;
    qu->cap = cap;
    return 0;
}

#define BIT_GET(b, i) (((b)[(i) >> 3] >> ((i) & 7)) & 1u)
#define BIT_SET(b, i) ((b)[(i) >> 3] |= (uint8_t)(1u << ((i) & 7)))

static size_t flood(const volume *v, uint16_t label, size_t seed, uint8_t *seen, lcc_queue *qu)
{
    const uint16_t *d = v->data;
    size_t nx = v->dim[0], ny = v->dim[1], nz = v->dim[2], nxy = nx * ny;
    size_t head = 0, tail = 0;
    if (queue_reserve(qu, 1))
        return (size_t)-1;
    qu->q[tail++] = (uint32_t)seed;
    BIT_SET(seen, seed);
    while (head < tail) {
        size_t idx = qu->q[head++];
        size_t i = idx % nx, j = (idx / nx) % ny, k = idx / nxy;
        size_t nb[6];
        int m = 0;
        if (i > 0) nb[m++] = idx - 1;
        if (i + 1 < nx) nb[m++] = idx + 1;
        if (j > 0) nb[m++] = idx - nx;
        if (j + 1 < ny) nb[m++] = idx + nx;
        if (k > 0) nb[m++] = idx - nxy;
        if (k + 1 < nz) nb[m++] = idx + nxy;
        for (int t = 0; t < m; t++) {
            size_t w = nb[t];
            if (d[w] == label && !BIT_GET(seen, w)) {
                if (queue_reserve(qu, tail + 1))
                    return (size_t)-1;
                BIT_SET(seen, w);
                qu->q[tail++] = (uint32_t)w;
            }
        }
    }
    return tail;
}

sd_status volume_keep_largest(volume *v, int label, volume_lcc_report *rep, sd_error *err)
{
    volume_lcc_report r = {0, 0, 0, 0};
    if (rep)
        *rep = r;
    if (v->type != VOLUME_LABEL)
        return sd_fail(err, SD_EFAIL, "volume_keep_largest: not a label volume");
    if (label < 0 || label > 65535)
        return sd_fail(err, SD_EFAIL, "volume_keep_largest: label %d out of range", label);
    size_t n = volume_count(v);
    uint16_t *d = v->data;
    uint16_t lab = (uint16_t)label;
    uint8_t *seen = calloc(n / 8 + 1, 1);
    lcc_queue qu = {NULL, 0};
    if (!seen)
        return sd_fail(err, SD_EFAIL, "volume_keep_largest: out of memory");
    size_t total = 0, best = 0, best_seed = 0;
    for (size_t i = 0; i < n; i++) {
        if (d[i] != lab || BIT_GET(seen, i))
            continue;
        size_t size = flood(v, lab, i, seen, &qu);
        if (size == (size_t)-1) {
            free(seen);
            free(qu.q);
            return sd_fail(err, SD_EFAIL, "volume_keep_largest: out of memory");
        }
        r.components++;
        total += size;
        if (size > best) {     /* ties: the first in index order wins */
            best = size;
            best_seed = i;
        }
    }
    if (r.components > 1) {
        memset(seen, 0, n / 8 + 1);
        if (flood(v, lab, best_seed, seen, &qu) == (size_t)-1) {
            free(seen);
            free(qu.q);
            return sd_fail(err, SD_EFAIL, "volume_keep_largest: out of memory");
        }
        for (size_t i = 0; i < n; i++)
            if (d[i] == lab && !BIT_GET(seen, i))
                d[i] = 0;
    }
    free(seen);
    free(qu.q);
    r.kept_voxels = best;
    r.dropped_voxels = total - best;
    r.dropped_components = r.components ? r.components - 1 : 0;
    if (rep)
        *rep = r;
    return SD_OK;
}

sd_status volume_pad(const volume *v, size_t n, volume *out, sd_error *err)
{
    size_t dim[3];
    for (int a = 0; a < 3; a++) {
        if (v->dim[a] > VOLUME_MAX_VOXELS || n > (VOLUME_MAX_VOXELS - v->dim[a]) / 2)
            return sd_fail(err, SD_EDATA, "volume: padding %zu makes the volume too large", n);
        dim[a] = v->dim[a] + 2 * n;
    }
    /* new index p' = p + n, so x = A (p' - n): the translation moves by
     * -n times the sum of the first three columns. */
    double aff[16];
    memcpy(aff, v->affine, sizeof aff);
    for (int r = 0; r < 3; r++)
        aff[4 * r + 3] -= (double)n * (aff[4 * r] + aff[4 * r + 1] + aff[4 * r + 2]);
    sd_status s = volume_create(out, dim, v->type, aff, err);
    if (s)
        return s;
    size_t es = element_size(v->type);
    const char *src = v->data;
    char *dst = out->data;
    size_t row = v->dim[0] * es;
    for (size_t k = 0; k < v->dim[2]; k++)
        for (size_t j = 0; j < v->dim[1]; j++)
            memcpy(dst + volume_index(out, n, j + n, k + n) * es, src + volume_index(v, 0, j, k) * es, row);
    /* keep the exact voxel sizes of the source (column norms unchanged) */
    memcpy(out->voxel, v->voxel, sizeof out->voxel);
    return SD_OK;
}

sd_status volume_mirror(volume *v, sd_error *err)
{
    (void)err;
    size_t nx = v->dim[0], rows = v->dim[1] * v->dim[2];
    if (v->type == VOLUME_LABEL) {
        uint16_t *d = v->data;
        for (size_t r = 0; r < rows; r++) {
            uint16_t *p = d + r * nx;
            for (size_t i = 0, e = nx - 1; i < e; i++, e--) {
                uint16_t t = p[i];
                p[i] = p[e];
                p[e] = t;
            }
        }
    } else {
        float *d = v->data;
        for (size_t r = 0; r < rows; r++) {
            float *p = d + r * nx;
            for (size_t i = 0, e = nx - 1; i < e; i++, e--) {
                float t = p[i];
                p[i] = p[e];
                p[e] = t;
            }
        }
    }
    /* A' = M A F with M = diag(-1, 1, 1) (x_mm -> -x_mm) and F the index
     * flip i -> nx-1-i: det A' = det A. Column 0 of A F is -A[:,0], the
     * translation is t + (nx-1) A[:,0]; then M negates row 0. */
    double *a = v->affine;
    double s = (double)(nx - 1);
    for (int r = 0; r < 3; r++) {
        a[4 * r + 3] += s * a[4 * r];
        a[4 * r] = -a[4 * r];
    }
    for (int c = 0; c < 4; c++)
        a[c] = -a[c];
    return SD_OK;
}

void volume_label_counts(const volume *v, size_t *counts, int max_label)
{
    if (max_label < 0)
        return;
    memset(counts, 0, ((size_t)max_label + 1) * sizeof *counts);
    size_t n = volume_count(v);
    if (v->type == VOLUME_LABEL) {
        const uint16_t *d = v->data;
        for (size_t i = 0; i < n; i++)
            if ((int)d[i] <= max_label)
                counts[d[i]]++;
    } else {
        const float *d = v->data;
        for (size_t i = 0; i < n; i++) {
            float x = d[i];
            if (x >= 0.0f && x <= (float)max_label && x == floorf(x))
                counts[(size_t)x]++;
        }
    }
}
