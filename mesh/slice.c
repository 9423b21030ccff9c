#include "slice.h"

#include <math.h>
#include <png.h>
#include <setjmp.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

#include "atomic.h"

/* In-plane axes (u horizontal, w vertical) for a plane normal to `axis`. */
static void plane_axes(int axis, int *u, int *w)
{
    *u = axis == 0 ? 1 : 0;
    *w = axis == 2 ? 1 : 2;
}

/* Inverse of the affine (mm -> continuous index); 0 on success. */
static int affine_inverse(const double *A, double inv[12])
{
    double a = A[0], b = A[1], c = A[2], d = A[4], e = A[5], f = A[6], g = A[8], h = A[9], i = A[10];
    double det = a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g);
    if (!(fabs(det) > 1e-300) || !isfinite(det))
        return -1;
    double m[9] = {(e * i - f * h) / det, (c * h - b * i) / det, (b * f - c * e) / det,
                   (f * g - d * i) / det, (a * i - c * g) / det, (c * d - a * f) / det,
                   (d * h - e * g) / det, (b * g - a * h) / det, (a * e - b * d) / det};
    for (int r = 0; r < 3; r++) {
        inv[4 * r + 0] = m[3 * r + 0];
        inv[4 * r + 1] = m[3 * r + 1];
        inv[4 * r + 2] = m[3 * r + 2];
        inv[4 * r + 3] = -(m[3 * r + 0] * A[3] + m[3 * r + 1] * A[7] + m[3 * r + 2] * A[11]);
    }
    return 0;
}

static double voxel_size(const volume *v, int a)
{
    const double *A = v->affine;
    return sqrt(A[a] * A[a] + A[4 + a] * A[4 + a] + A[8 + a] * A[8 + a]);
}

sd_status slice_index_through(const volume *img, int axis, const double p[3], long *index, sd_error *err)
{
    if (axis < 0 || axis > 2)
        return sd_fail(err, SD_EUSAGE, "slice: axis must be 0, 1 or 2");
    double inv[12];
    if (affine_inverse(img->affine, inv))
        return sd_fail(err, SD_EDATA, "slice: the image affine is singular");
    double q = inv[4 * axis] * p[0] + inv[4 * axis + 1] * p[1] + inv[4 * axis + 2] * p[2] + inv[4 * axis + 3];
    double r = floor(q + 0.5);
    if (!isfinite(q) || r < 0 || r > (double)(img->dim[axis] - 1))
        return sd_fail(err, SD_EDATA, "slice: the point (%g, %g, %g) mm lies outside the image along axis %c (index %.1f, "
                       "image 0..%zu)", p[0], p[1], p[2], "ijk"[axis], q, img->dim[axis] - 1);
    *index = (long)r;
    return SD_OK;
}

sd_status slice_surface_centroid(const mesh *m, double c[3], sd_error *err)
{
    double acc[3] = {0, 0, 0}, area = 0;
    for (size_t t = 0; t < m->nf; t++) {
        const double *a = m->v + 3 * (size_t)m->f[3 * t], *b = m->v + 3 * (size_t)m->f[3 * t + 1],
                     *d = m->v + 3 * (size_t)m->f[3 * t + 2];
        double ab[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]}, ad[3] = {d[0] - a[0], d[1] - a[1], d[2] - a[2]};
        double n[3] = {ab[1] * ad[2] - ab[2] * ad[1], ab[2] * ad[0] - ab[0] * ad[2], ab[0] * ad[1] - ab[1] * ad[0]};
        double A = 0.5 * sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2]);
        for (int k = 0; k < 3; k++)
            acc[k] += A * (a[k] + b[k] + d[k]) / 3;
        area += A;
    }
    if (!(area > 0))
        return sd_fail(err, SD_EDATA, "slice: the surface has no area (no centroid)");
    for (int k = 0; k < 3; k++)
        c[k] = acc[k] / area;
    return SD_OK;
}

sd_status slice_intersect(const volume *img, const mesh *m, int axis, double index, double **seg, size_t *nseg,
                          sd_error *err)
{
    *seg = NULL;
    *nseg = 0;
    if (axis < 0 || axis > 2)
        return sd_fail(err, SD_EUSAGE, "slice: axis must be 0, 1 or 2");
    double inv[12];
    if (affine_inverse(img->affine, inv))
        return sd_fail(err, SD_EDATA, "slice: the image affine is singular");
    int u, w;
    plane_axes(axis, &u, &w);
    double *idx = malloc((m->nv ? m->nv : 1) * 3 * sizeof *idx);
    if (!idx)
        return sd_fail(err, SD_EFAIL, "slice: out of memory");
    for (size_t i = 0; i < m->nv; i++) {
        const double *x = m->v + 3 * i;
        for (int r = 0; r < 3; r++)
            idx[3 * i + r] = inv[4 * r] * x[0] + inv[4 * r + 1] * x[1] + inv[4 * r + 2] * x[2] + inv[4 * r + 3];
    }
    size_t cap = 0, n = 0;
    double *out = NULL;
    for (size_t t = 0; t < m->nf; t++) {
        const double *P[3];
        double s[3];
        int above = 0;
        for (int k = 0; k < 3; k++) {
            P[k] = idx + 3 * (size_t)m->f[3 * t + k];
            s[k] = P[k][axis] - index;
            above += s[k] >= 0;
        }
        if (above == 0 || above == 3)
            continue;
        double pt[2][2];
        int np = 0;
        for (int k = 0; k < 3 && np < 2; k++) {
            int l = (k + 1) % 3;
            if ((s[k] >= 0) == (s[l] >= 0))
                continue;
            double tt = s[k] / (s[k] - s[l]);
            pt[np][0] = P[k][u] + tt * (P[l][u] - P[k][u]);
            pt[np][1] = P[k][w] + tt * (P[l][w] - P[k][w]);
            np++;
        }
        if (np < 2)
            continue;
        if (n == cap) {
            cap = cap ? 2 * cap : 1024;
            double *o = realloc(out, 4 * cap * sizeof *o);
            if (!o) {
                free(out);
                free(idx);
                return sd_fail(err, SD_EFAIL, "slice: out of memory");
            }
            out = o;
        }
        memcpy(out + 4 * n, pt, 4 * sizeof(double));
        n++;
    }
    free(idx);
    *seg = out;
    *nseg = n;
    return SD_OK;
}

/* Blend an anti-aliased segment (pixel coordinates) into the picture. */
static void draw_segment(unsigned char *rgb, size_t W, size_t H, double x0, double y0, double x1, double y1,
                         double width, const unsigned char col[3])
{
    double hw = 0.5 * width;
    double xmin = fmin(x0, x1) - hw - 1, xmax = fmax(x0, x1) + hw + 1;
    double ymin = fmin(y0, y1) - hw - 1, ymax = fmax(y0, y1) + hw + 1;
    if (xmax < 0 || ymax < 0 || xmin > (double)W || ymin > (double)H)
        return;
    long ix0 = (long)fmax(0, floor(xmin)), ix1 = (long)fmin((double)W - 1, ceil(xmax));
    long iy0 = (long)fmax(0, floor(ymin)), iy1 = (long)fmin((double)H - 1, ceil(ymax));
    double dx = x1 - x0, dy = y1 - y0, L2 = dx * dx + dy * dy;
    for (long py = iy0; py <= iy1; py++)
        for (long px = ix0; px <= ix1; px++) {
            double cx = (double)px + 0.5, cy = (double)py + 0.5;
            double t = L2 > 0 ? ((cx - x0) * dx + (cy - y0) * dy) / L2 : 0;
            t = fmin(1, fmax(0, t));
            double ex = x0 + t * dx - cx, ey = y0 + t * dy - cy;
            double d = sqrt(ex * ex + ey * ey);
            double a = fmin(1, fmax(0, hw + 0.5 - d));
            if (a <= 0)
                continue;
            unsigned char *q = rgb + 3 * ((size_t)py * W + (size_t)px);
            for (int c = 0; c < 3; c++)
                q[c] = (unsigned char)lround(q[c] * (1 - a) + col[c] * a);
        }
}

sd_status slice_render(const volume *img, const slice_params *p, const slice_surface *s, size_t ns,
                       unsigned char **rgb, slice_report *rep, sd_error *err)
{
    slice_report local;
    if (!rep)
        rep = &local;
    memset(rep, 0, sizeof *rep);
    *rgb = NULL;
    int axis = p->axis;
    if (axis < 0 || axis > 2)
        return sd_fail(err, SD_EUSAGE, "slice: axis must be i, j or k");
    if (p->index < 0 || (size_t)p->index >= img->dim[axis])
        return sd_fail(err, SD_EUSAGE, "slice: index %ld outside 0..%zu of axis %c", p->index, img->dim[axis] - 1,
                       "ijk"[axis]);
    if (!(p->scale > 0) || p->scale > 64)
        return sd_fail(err, SD_EUSAGE, "slice: scale must be in (0, 64]");
    int u, w;
    plane_axes(axis, &u, &w);
    double vu = voxel_size(img, u), vw = voxel_size(img, w);
    if (!(vu > 0 && vw > 0))
        return sd_fail(err, SD_EDATA, "slice: zero voxel size");
    double ppm = p->scale / fmin(vu, vw);          /* pixels per mm */
    double pu = vu * ppm, pw = vw * ppm;            /* pixels per voxel along u, w */
    size_t W = (size_t)lround((double)img->dim[u] * pu), H = (size_t)lround((double)img->dim[w] * pw);
    if (W == 0)
        W = 1;
    if (H == 0)
        H = 1;
    if ((double)W * (double)H > 1e8)
        return sd_fail(err, SD_EUSAGE, "slice: picture of %zu x %zu pixels is too large; lower --scale", W, H);
    unsigned char *pic = malloc(3 * W * H);
    if (!pic)
        return sd_fail(err, SD_EFAIL, "slice: out of memory");
    /* grey levels of the slice */
    size_t nu = img->dim[u], nw = img->dim[w];
    size_t stride[3] = {1, img->dim[0], img->dim[0] * img->dim[1]};
    size_t base = (size_t)p->index * stride[axis];
    /* grey scale from the whole volume, so slices of one image compare */
    double lo = INFINITY, hi = -INFINITY;
    size_t total = img->dim[0] * img->dim[1] * img->dim[2];
    for (size_t at = 0; at < total; at++) {
        double x = img->type == VOLUME_LABEL ? ((const uint16_t *)img->data)[at] : ((const float *)img->data)[at];
        if (isfinite(x)) {
            lo = fmin(lo, x);
            hi = fmax(hi, x);
        }
    }
    if (img->type == VOLUME_LABEL) {
        lo = 0;
        if (hi < 1)
            hi = 1;
    }
    for (size_t py = 0; py < H; py++) {
        double wc = ((double)(H - 1 - py) + 0.5) / pw - 0.5;
        long b = lround(wc);
        if (b < 0)
            b = 0;
        if ((size_t)b >= nw)
            b = (long)nw - 1;
        for (size_t px = 0; px < W; px++) {
            double uc = ((double)px + 0.5) / pu - 0.5;
            long a = lround(uc);
            if (a < 0)
                a = 0;
            if ((size_t)a >= nu)
                a = (long)nu - 1;
            size_t at = base + (size_t)a * stride[u] + (size_t)b * stride[w];
            double g;
            if (img->type == VOLUME_LABEL) {
                unsigned L = ((const uint16_t *)img->data)[at];
                g = L ? 80 + 120 * (double)L / hi : 0;
            } else {
                double x = ((const float *)img->data)[at];
                g = isfinite(x) && hi > lo ? 255 * (x - lo) / (hi - lo) : 0;
            }
            unsigned char gv = (unsigned char)lround(fmin(255, fmax(0, g)));
            unsigned char *q = pic + 3 * (py * W + px);
            q[0] = q[1] = q[2] = gv;
        }
    }
    double lw = p->line_width > 0 ? p->line_width : fmax(1.5, p->scale / 2);
    for (size_t k = 0; k < ns; k++) {
        double *seg;
        size_t n;
        sd_status st = slice_intersect(img, s[k].m, axis, (double)p->index, &seg, &n, err);
        if (st) {
            free(pic);
            return st;
        }
        for (size_t q = 0; q < n; q++) {
            const double *g = seg + 4 * q;
            /* index -> pixel: centre of voxel a is at (a + 0.5) * pu */
            double x0 = (g[0] + 0.5) * pu, y0 = (double)H - (g[1] + 0.5) * pw;
            double x1 = (g[2] + 0.5) * pu, y1 = (double)H - (g[3] + 0.5) * pw;
            draw_segment(pic, W, H, x0, y0, x1, y1, lw, s[k].rgb);
        }
        free(seg);
        if (k < 16)
            rep->segments[k] = n;
        rep->segments_total += n;
    }
    rep->width = W;
    rep->height = H;
    *rgb = pic;
    return SD_OK;
}

typedef struct {
    jmp_buf jb;
    char msg[256];
} png_err_ctx;

static void png_error_fn(png_structp png, png_const_charp msg)
{
    png_err_ctx *c = png_get_error_ptr(png);
    snprintf(c->msg, sizeof c->msg, "%s", msg);
    longjmp(c->jb, 1);
}

static void png_warn_fn(png_structp png, png_const_charp msg)
{
    (void)png;
    (void)msg;
}

/* The libpng part, apart so that nothing the caller owns lives across the
 * longjmp. Returns 0 on success. */
static int png_encode(FILE *fp, const unsigned char *rgb, size_t W, size_t H, png_err_ctx *ctx)
{
    png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, ctx, png_error_fn, png_warn_fn);
    if (!png) {
        snprintf(ctx->msg, sizeof ctx->msg, "cannot create PNG writer");
        return -1;
    }
    png_infop info = png_create_info_struct(png);
    if (!info) {
        png_destroy_write_struct(&png, NULL);
        snprintf(ctx->msg, sizeof ctx->msg, "cannot create PNG info");
        return -1;
    }
    if (setjmp(ctx->jb)) {
        png_destroy_write_struct(&png, &info);
        return -1;
    }
    png_init_io(png, fp);
    png_set_IHDR(png, info, (png_uint_32)W, (png_uint_32)H, 8, PNG_COLOR_TYPE_RGB, PNG_INTERLACE_NONE,
                 PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
    png_write_info(png, info);
    for (size_t y = 0; y < H; y++)
        png_write_row(png, (png_const_bytep)(rgb + 3 * W * y));
    png_write_end(png, NULL);
    png_destroy_write_struct(&png, &info);
    return 0;
}

sd_status slice_write_png(const char *path, const unsigned char *rgb, size_t width, size_t height, sd_error *err)
{
    if (width == 0 || height == 0 || width > 0x7fffffff || height > 0x7fffffff)
        return sd_fail(err, SD_EFAIL, "%s: bad picture size %zu x %zu", path, width, height);
    atomic_file af;
    sd_status s = atomic_file_open(&af, path, "wb", err);
    if (s)
        return s;
    png_err_ctx ctx;
    ctx.msg[0] = '\0';
    int ok = png_encode(af.fp, rgb, width, height, &ctx) == 0;
    s = atomic_file_close(&af, ok, err);
    if (!ok)
        return sd_fail(err, SD_EFAIL, "%s: PNG: %s", path, ctx.msg);
    return s;
}

int slice_parse_colour(const char *s, unsigned char rgb[3])
{
    static const struct {
        const char *name;
        unsigned char c[3];
    } names[] = {{"red", {230, 30, 30}},     {"blue", {40, 90, 255}},     {"green", {30, 200, 60}},
                 {"yellow", {250, 220, 0}},  {"cyan", {0, 210, 230}},     {"magenta", {230, 0, 200}},
                 {"orange", {255, 140, 0}},  {"white", {255, 255, 255}},  {"black", {0, 0, 0}}};
    for (size_t k = 0; k < sizeof names / sizeof names[0]; k++)
        if (strcasecmp(s, names[k].name) == 0) {
            memcpy(rgb, names[k].c, 3);
            return 0;
        }
    if (s[0] == '#' && strlen(s) == 7) {
        unsigned v[3];
        for (int c = 0; c < 3; c++) {
            char h[3] = {s[1 + 2 * c], s[2 + 2 * c], 0};
            char *end;
            v[c] = (unsigned)strtoul(h, &end, 16);
            if (*end)
                return -1;
        }
        for (int c = 0; c < 3; c++)
            rgb[c] = (unsigned char)v[c];
        return 0;
    }
    return -1;
}
