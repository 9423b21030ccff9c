/* Voxel smoothing of one label, box or Gaussian; see smooth.h.
 *
 * Both filters sweep the output region slice by slice (k), keeping a ring
 * of xy-filtered slices, so every pass reads and writes memory in order
 * and the working set is a few slices:
 *   x: per row of labels a 0/1 byte row, filtered along i;
 *   y: rows of x-filtered data combined whole rows at a time;
 *   z: xy-filtered slices combined whole slices at a time.
 * The box filter keeps exact integer counts (uint16: n^3 <= 39^3) in
 * running sums -- add the entering row/slice, subtract the leaving one --
 * so its cost per voxel does not depend on n; the Gaussian accumulates
 * 2R+1 weighted rows/slices in double. */
#include "smooth.h"

#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

void smooth_params_default(smooth_params *p)
{
    p->kind = SMOOTH_BOX;
    p->box = 7;
    p->sigma = 1.0;
    p->truncate = 4.0;
}

typedef struct {
    const uint16_t *lab;
    size_t nx, ny, nz;
    uint16_t label;
    long pad;                   /* output index = input index + pad */
    long l0[3], l1[3];          /* label box, inclusive, OUTPUT indices */
    long r0[3];                 /* region origin, output indices */
    size_t rn[3];               /* region size */
    long r;                     /* kernel radius */
    float *out;                 /* output data */
    size_t onx, ony;            /* output dims (x, y) */
} sm_ctx;

/* Small loops written with GCC/Clang vector extensions, 8 lanes of 16 bits
 * (one SSE2 / NEON register), since -O2 does not vectorise loops of
 * unknown length. Loads and stores go through memcpy (unaligned). */
typedef uint16_t u16x8 __attribute__((vector_size(16)));
typedef uint8_t u8x8 __attribute__((vector_size(8)));
typedef float f32x8 __attribute__((vector_size(32)));

static inline u16x8 ld16(const uint16_t *p)
{
    u16x8 v;
    memcpy(&v, p, sizeof v);
    return v;
}

static inline void st16(uint16_t *p, u16x8 v) { memcpy(p, &v, sizeof v); }

/* d = p + a - b (d may be p); a or b may be NULL (an all-zero row). */
static void rows_addsub(uint16_t *d, const uint16_t *p, const uint16_t *a, const uint16_t *b, size_t n)
{
    size_t i = 0;
    if (a && b) {
        for (; i + 8 <= n; i += 8)
            st16(d + i, ld16(p + i) + ld16(a + i) - ld16(b + i));
        for (; i < n; i++)
            d[i] = (uint16_t)(p[i] + a[i] - b[i]);
    } else if (a) {
        for (; i + 8 <= n; i += 8)
            st16(d + i, ld16(p + i) + ld16(a + i));
        for (; i < n; i++)
            d[i] = (uint16_t)(p[i] + a[i]);
    } else if (b) {
        for (; i + 8 <= n; i += 8)
            st16(d + i, ld16(p + i) - ld16(b + i));
        for (; i < n; i++)
            d[i] = (uint16_t)(p[i] - b[i]);
    } else if (d != p) {
        memcpy(d, p, n * sizeof *d);
    }
}

/* o = q * inv as float */
static void counts_to_float(float *o, const uint16_t *q, float inv, size_t n)
{
    size_t i = 0;
    f32x8 s = {inv, inv, inv, inv, inv, inv, inv, inv};
    for (; i + 8 <= n; i += 8) {
        f32x8 f = __builtin_convertvector(ld16(q + i), f32x8) * s;
        memcpy(o + i, &f, sizeof f);
    }
    for (; i < n; i++)
        o[i] = (float)q[i] * inv;
}

/* number of p[i] == L */
static size_t count_eq(const uint16_t *p, size_t n, uint16_t L)
{
    size_t total = 0, i = 0;
    while (i + 8 <= n) {
        u16x8 acc = {0};
        size_t end = i + 8 * (size_t)65535 < n ? i + 8 * (size_t)65535 : n;
        for (; i + 8 <= end; i += 8)
            acc -= (u16x8)(ld16(p + i) == L);      /* true lanes are all ones: -1 */
        for (int k = 0; k < 8; k++)
            total += acc[k];
    }
    for (; i < n; i++)
        total += p[i] == L;
    return total;
}

/* t[i] = (p[i] == L) as 0/1 bytes */
static void mark_eq(uint8_t *t, const uint16_t *p, size_t n, uint16_t L)
{
    size_t i = 0;
    for (; i + 8 <= n; i += 8) {
        u8x8 b = __builtin_convertvector((u16x8)(ld16(p + i) == L), u8x8) & 1;
        memcpy(t + i, &b, sizeof b);
    }
    for (; i < n; i++)
        t[i] = p[i] == L;
}

static long lmax(long a, long b) { return a > b ? a : b; }
static long lmin(long a, long b) { return a < b ? a : b; }

/* Label row (output coordinates oj, ok) as bytes t[m] = B(x0 + m), m in
 * [0, len); returns 0 (t untouched) when the row holds no label voxel. */
static int label_row(const sm_ctx *c, long x0, size_t len, long oj, long ok, uint8_t *t)
{
    if (oj < c->l0[1] || oj > c->l1[1] || ok < c->l0[2] || ok > c->l1[2])
        return 0;
    memset(t, 0, len);
    long a = lmax(x0, c->l0[0]), b = lmin(x0 + (long)len - 1, c->l1[0]);
    const uint16_t *row = c->lab + ((size_t)(ok - c->pad) * c->ny + (size_t)(oj - c->pad)) * c->nx;
    if (a <= b)
        mark_eq(t + (a - x0), row + (a - c->pad), (size_t)(b - a + 1), c->label);
    return 1;
}

/* ---- box ---------------------------------------------------------------- */

/* x-filtered row j (output coordinates) of slice k: counts over the window
 * for i in the region. Returns 0 for an all-zero row. */
static int box_xrow(const sm_ctx *c, long j, long k, uint8_t *t, uint16_t *dst)
{
    size_t X = c->rn[0];
    long r = c->r;
    if (!label_row(c, c->r0[0] - r, X + 2 * (size_t)r, j, k, t))
        return 0;
    unsigned s = 0;
    for (long m = 0; m < 2 * r; m++)
        s += t[m];
    for (size_t i = 0; i < X; i++) {
        s += t[i + 2 * (size_t)r];
        dst[i] = (uint16_t)s;
        s -= t[i];
    }
    return 1;
}

/* xy-filtered slice k into dst (Y rows of X). sx: scratch of Y + 2r + 1
 * rows. Returns 0 for an all-zero slice. */
static int box_xyslice(const sm_ctx *c, long k, uint8_t *t, uint16_t *sx, uint8_t *nz, uint16_t *dst)
{
    if (k < c->l0[2] || k > c->l1[2])
        return 0;
    size_t X = c->rn[0], Y = c->rn[1];
    long r = c->r, jfirst = c->r0[1] - 1 - r;     /* sx row q is j = jfirst + q */
    size_t nrows = Y + 2 * (size_t)r + 1;
    int any = 0;
    for (size_t q = 0; q < nrows; q++) {
        nz[q] = (uint8_t)box_xrow(c, jfirst + (long)q, k, t, sx + q * X);
        any |= nz[q];
    }
    if (!any)
        return 0;
    /* running sum over rows: S(j) = S(j-1) + Sx(j+r) - Sx(j-r-1); dst row
     * jj holds S(r0 + jj); S(r0) = rows q = 1 .. 2r+1 */
    memset(dst, 0, X * sizeof *dst);
    for (size_t q = 1; q <= 2 * (size_t)r + 1; q++)
        if (nz[q])
            rows_addsub(dst, dst, sx + q * X, NULL, X);
    for (size_t jj = 1; jj < Y; jj++) {
        size_t qin = jj + 2 * (size_t)r + 1, qout = jj;
        rows_addsub(dst + jj * X, dst + (jj - 1) * X, nz[qin] ? sx + qin * X : NULL,
                    nz[qout] ? sx + qout * X : NULL, X);
    }
    return 1;
}

static sd_status box_filter(const sm_ctx *c, int n, sd_error *err)
{
    size_t X = c->rn[0], Y = c->rn[1], Z = c->rn[2];
    long r = c->r;
    size_t ring = 2 * (size_t)r + 2, plane = X * Y;
    uint8_t *t = malloc(X + 2 * (size_t)r + 1);
    uint16_t *sx = malloc((Y + 2 * (size_t)r + 1) * X * sizeof *sx);
    uint8_t *nzrow = malloc(Y + 2 * (size_t)r + 1);
    uint16_t *rs = malloc(ring * plane * sizeof *rs);
    uint8_t *rnz = calloc(ring, 1);
    uint16_t *acc = calloc(plane, sizeof *acc);
    sd_status st = SD_OK;
    if (!t || !sx || !nzrow || !rs || !rnz || !acc) {
        st = sd_fail(err, SD_EFAIL, "smooth: out of memory (region %zu x %zu x %zu)", X, Y, Z);
        goto done;
    }
    const float inv = (float)(1.0 / ((double)n * n * n));
    long kfirst = c->r0[2] - 1 - r;                  /* ring slot of slice k: (k - kfirst) % ring */
#define SLOT(k) ((size_t)((k) - kfirst) % ring)
    /* acc = S(r0 - 1) = slices r0-1-r .. r0-1+r */
    for (long k = kfirst; k <= c->r0[2] - 1 + r; k++) {
        size_t s = SLOT(k);
        rnz[s] = (uint8_t)box_xyslice(c, k, t, sx, nzrow, rs + s * plane);
        if (rnz[s])
            rows_addsub(acc, acc, rs + s * plane, NULL, plane);
    }
    for (size_t kk = 0; kk < Z; kk++) {
        long k = c->r0[2] + (long)kk;
        size_t sin = SLOT(k + r), sout = SLOT(k - r - 1);
        rnz[sin] = (uint8_t)box_xyslice(c, k + r, t, sx, nzrow, rs + sin * plane);
        rows_addsub(acc, acc, rnz[sin] ? rs + sin * plane : NULL, rnz[sout] ? rs + sout * plane : NULL, plane);
        rnz[sout] = 0;          /* k-r-1 leaves the window for good */
        size_t nacc = 0;        /* nonzero slices in the window */
        for (size_t s = 0; s < ring; s++)
            nacc += rnz[s];
        if (!nacc)
            continue;           /* an all-zero output slice: already zero */
        for (size_t jj = 0; jj < Y; jj++) {
            float *o = c->out + ((size_t)k * c->ony + (size_t)c->r0[1] + jj) * c->onx + (size_t)c->r0[0];
            counts_to_float(o, acc + jj * X, inv, X);
        }
    }
#undef SLOT
done:
    free(t);
    free(sx);
    free(nzrow);
    free(rs);
    free(rnz);
    free(acc);
    return st;
}

/* ---- Gaussian ------------------------------------------------------------ */

/* xy-filtered slice k (double, Y rows of X); 0 for an all-zero slice. */
static int gauss_xyslice(const sm_ctx *c, long k, const double *w, uint8_t *t, double *gx, uint8_t *nz,
                         double *dst)
{
    if (k < c->l0[2] || k > c->l1[2])
        return 0;
    size_t X = c->rn[0], Y = c->rn[1];
    long r = c->r, jfirst = c->r0[1] - r;           /* gx row q is j = jfirst + q */
    size_t nrows = Y + 2 * (size_t)r, taps = 2 * (size_t)r + 1;
    int any = 0;
    for (size_t q = 0; q < nrows; q++) {
        nz[q] = (uint8_t)label_row(c, c->r0[0] - r, X + 2 * (size_t)r, jfirst + (long)q, k, t);
        if (!nz[q])
            continue;
        any = 1;
        double *g = gx + q * X;
        for (size_t i = 0; i < X; i++) {
            double s = 0;
            for (size_t d = 0; d < taps; d++)
                s += w[d] * t[i + d];
            g[i] = s;
        }
    }
    if (!any)
        return 0;
    for (size_t jj = 0; jj < Y; jj++) {
        double *o = dst + jj * X;
        memset(o, 0, X * sizeof *o);
        for (size_t d = 0; d < taps; d++) {
            size_t q = jj + d;
            if (!nz[q])
                continue;
            const double *g = gx + q * X;
            for (size_t i = 0; i < X; i++)
                o[i] += w[d] * g[i];
        }
    }
    return 1;
}

static sd_status gauss_filter(const sm_ctx *c, const double *w, sd_error *err)
{
    size_t X = c->rn[0], Y = c->rn[1], Z = c->rn[2];
    long r = c->r;
    size_t taps = 2 * (size_t)r + 1, plane = X * Y;
    uint8_t *t = malloc(X + taps);
    double *gx = malloc((Y + taps) * X * sizeof *gx);
    uint8_t *nzrow = malloc(Y + taps);
    double *rs = malloc(taps * plane * sizeof *rs);
    uint8_t *rnz = calloc(taps, 1);
    double *acc = malloc(X * sizeof *acc);
    sd_status st = SD_OK;
    if (!t || !gx || !nzrow || !rs || !rnz || !acc) {
        st = sd_fail(err, SD_EFAIL, "smooth: out of memory (region %zu x %zu x %zu)", X, Y, Z);
        goto done;
    }
    long kfirst = c->r0[2] - r;
#define SLOT(k) ((size_t)((k) - kfirst) % taps)
    for (long k = kfirst; k < c->r0[2] + r; k++)
        rnz[SLOT(k)] = (uint8_t)gauss_xyslice(c, k, w, t, gx, nzrow, rs + SLOT(k) * plane);
    for (size_t kk = 0; kk < Z; kk++) {
        long k = c->r0[2] + (long)kk;
        size_t sin = SLOT(k + r);
        rnz[sin] = (uint8_t)gauss_xyslice(c, k + r, w, t, gx, nzrow, rs + sin * plane);
        int any = 0;
        for (size_t d = 0; d < taps; d++)
            any |= rnz[d];
        if (!any)
            continue;
        for (size_t jj = 0; jj < Y; jj++) {
            memset(acc, 0, X * sizeof *acc);
            for (size_t d = 0; d < taps; d++) {
                size_t s = SLOT(k - r + (long)d);
                if (!rnz[s])
                    continue;
                const double *g = rs + s * plane + jj * X;
                for (size_t i = 0; i < X; i++)
                    acc[i] += w[d] * g[i];
            }
            float *o = c->out + ((size_t)k * c->ony + (size_t)c->r0[1] + jj) * c->onx + (size_t)c->r0[0];
            for (size_t i = 0; i < X; i++)
                o[i] = (float)acc[i];
        }
    }
#undef SLOT
done:
    free(t);
    free(gx);
    free(nzrow);
    free(rs);
    free(rnz);
    free(acc);
    return st;
}

/* ---- driver ---------------------------------------------------------------- */

sd_status smooth_label(const volume *labels, int label, const smooth_params *p, const char *name, volume *out,
                       smooth_info *info, sd_error *err)
{
    smooth_info dummy;
    if (!info)
        info = &dummy;
    memset(info, 0, sizeof *info);
    memset(out, 0, sizeof *out);
    if (labels->type != VOLUME_LABEL)
        return sd_fail(err, SD_EDATA, "%s: not a label volume (integer data expected)", name);
    if (label < 0 || label > 65535)
        return sd_fail(err, SD_EUSAGE, "%s: label %d outside [0, 65535]", name, label);
    long r;
    double *w = NULL;
    if (p->kind == SMOOTH_BOX) {
        if (p->box < 1 || p->box > SMOOTH_BOX_MAX || p->box % 2 == 0)
            return sd_fail(err, SD_EUSAGE, "%s: box size %d: must be odd, 1 to %d", name, p->box, SMOOTH_BOX_MAX);
        r = p->box / 2;
    } else if (p->kind == SMOOTH_GAUSSIAN) {
        if (!(p->sigma > 0.0) || !isfinite(p->sigma) || !(p->truncate > 0.0) || !isfinite(p->truncate))
            return sd_fail(err, SD_EUSAGE, "%s: sigma and truncate must be positive", name);
        double rr = floor(p->truncate * p->sigma + 0.5);    /* scipy: int(truncate * sd + 0.5) */
        if (rr > 1000)
            return sd_fail(err, SD_EUSAGE, "%s: Gaussian kernel radius %.0f voxels is too large", name, rr);
        r = (long)rr;
        w = malloc((2 * (size_t)r + 1) * sizeof *w);
        if (!w)
            return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
        double sum = 0;
        for (long d = -r; d <= r; d++)
            sum += w[d + r] = exp(-0.5 * (double)(d * d) / (p->sigma * p->sigma));
        for (long d = -r; d <= r; d++)
            w[d + r] /= sum;    /* the kernel sums to 1 (SPEC §3; eq. 3.8 corrected) */
    } else {
        return sd_fail(err, SD_EUSAGE, "%s: unknown filter", name);
    }
    info->radius = (int)r;

    /* the label's bounding box */
    const uint16_t *lab = labels->data;
    size_t nx = labels->dim[0], ny = labels->dim[1], nz = labels->dim[2];
    size_t lo[3] = {SIZE_MAX, SIZE_MAX, SIZE_MAX}, hi[3] = {0, 0, 0}, count = 0;
    const uint16_t L = (uint16_t)label;
    for (size_t k = 0; k < nz; k++)
        for (size_t j = 0; j < ny; j++) {
            const uint16_t *row = lab + (k * ny + j) * nx;
            size_t c = count_eq(row, nx, L);
            if (!c)
                continue;
            count += c;
            size_t a = 0, b = nx - 1;
            while (row[a] != L)
                a++;
            while (row[b] != L)
                b--;
            if (a < lo[0]) lo[0] = a;
            if (b > hi[0]) hi[0] = b;
            if (j < lo[1]) lo[1] = j;
            if (j > hi[1]) hi[1] = j;
            if (k < lo[2]) lo[2] = k;
            if (k > hi[2]) hi[2] = k;
        }
    if (!count) {
        free(w);
        return sd_fail(err, SD_EDATA, "%s: no voxels with label %d", name, label);
    }
    info->voxels = count;
    int pad = 0;
    for (int a = 0; a < 3; a++) {
        info->label_lo[a] = lo[a];
        info->label_hi[a] = hi[a];
        if (lo[a] == 0 || hi[a] == labels->dim[a] - 1)
            pad = 1;
    }
    info->padded = pad;

    /* output grid */
    size_t odim[3];
    double aff[16];
    memcpy(aff, labels->affine, sizeof aff);
    for (int a = 0; a < 3; a++)
        odim[a] = labels->dim[a] + 2 * (size_t)pad;
    if (pad)    /* index p' = p + 1: x = A (p' - 1) */
        for (int row = 0; row < 3; row++)
            aff[4 * row + 3] -= aff[4 * row] + aff[4 * row + 1] + aff[4 * row + 2];
    sd_status s = volume_create(out, odim, VOLUME_FLOAT, aff, err);
    if (s) {
        free(w);
        return s;
    }
    memcpy(out->voxel, labels->voxel, sizeof out->voxel);

    sm_ctx c;
    c.lab = lab;
    c.nx = nx;
    c.ny = ny;
    c.nz = nz;
    c.label = L;
    c.pad = pad;
    c.r = r;
    c.out = out->data;
    c.onx = odim[0];
    c.ony = odim[1];
    for (int a = 0; a < 3; a++) {
        c.l0[a] = (long)lo[a] + pad;
        c.l1[a] = (long)hi[a] + pad;
        long a0 = lmax(0, c.l0[a] - r), a1 = lmin((long)odim[a], c.l1[a] + r + 1);
        c.r0[a] = a0;
        c.rn[a] = (size_t)(a1 - a0);
        info->lo[a] = (size_t)a0;
        info->hi[a] = (size_t)a1;
    }
    s = p->kind == SMOOTH_BOX ? box_filter(&c, p->box, err) : gauss_filter(&c, w, err);
    free(w);
    if (s)
        volume_free(out);
    return s;
}
