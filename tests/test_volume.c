/* Volumes: create, NIfTI write/read round trips (.nii, .nii.gz, oblique
 * anisotropic sform, qform, uint16 labels, floats), determinism, header
 * validation, largest component, padding, mirroring, index <-> mm. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>
#include <zlib.h>

#include <nifti2_io.h>

#include "check.h"
#include "volume.h"

static char tmpdir[2048];

static const char *tmp_path(const char *name)
{
    static char buf[8][4096];
    static int n;
    char *b = buf[n++ % 8];
    snprintf(b, 4096, "%.2000s/%.1000s", tmpdir, name);
    return b;
}

/* An oblique, anisotropic affine: R(axis, angle) diag(dx, dy, dz), offset t. */
static void oblique_affine(double a[16], double sign)
{
    double ax[3] = {0.3, -0.5, 0.8}, n = sqrt(0.09 + 0.25 + 0.64);
    for (int i = 0; i < 3; i++)
        ax[i] /= n;
    double th = 0.7, c = cos(th), s = sin(th), C = 1 - c;
    double r[3][3] = {
        {c + ax[0] * ax[0] * C, ax[0] * ax[1] * C - ax[2] * s, ax[0] * ax[2] * C + ax[1] * s},
        {ax[1] * ax[0] * C + ax[2] * s, c + ax[1] * ax[1] * C, ax[1] * ax[2] * C - ax[0] * s},
        {ax[2] * ax[0] * C - ax[1] * s, ax[2] * ax[1] * C + ax[0] * s, c + ax[2] * ax[2] * C},
    };
    double vox[3] = {0.34, 0.38, 0.52 * sign};
    double t[3] = {-87.3, 12.55, 40.125};
    memset(a, 0, 16 * sizeof *a);
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j < 3; j++)
            a[4 * i + j] = r[i][j] * vox[j];
        a[4 * i + 3] = t[i];
    }
    a[15] = 1;
}

static double det3(const double *a)
{
    return a[0] * (a[5] * a[10] - a[6] * a[9]) - a[1] * (a[4] * a[10] - a[6] * a[8]) +
           a[2] * (a[4] * a[9] - a[5] * a[8]);
}

/* |got - want| <= 1e-6 max(1, |want|) for every element: float32 storage. */
static int affine_close(const double *got, const double *want, double rel)
{
    for (int i = 0; i < 16; i++)
        if (!(fabs(got[i] - want[i]) <= rel * fmax(1.0, fabs(want[i]))))
            return 0;
    return 1;
}

static size_t read_file(const char *path, unsigned char **out)
{
    gzFile g = gzopen(path, "rb");    /* transparent for uncompressed files */
    size_t cap = 1 << 16, n = 0;
    unsigned char *b = malloc(cap);
    for (;;) {
        int r = gzread(g, b + n, (unsigned)(cap - n));
        if (r <= 0)
            break;
        n += (size_t)r;
        if (n == cap)
            b = realloc(b, cap *= 2);
    }
    gzclose(g);
    *out = b;
    return n;
}

static size_t read_raw(const char *path, unsigned char **out)
{
    FILE *f = fopen(path, "rb");
    size_t cap = 1 << 16, n = 0;
    unsigned char *b = malloc(cap);
    size_t r;
    while (f && (r = fread(b + n, 1, cap - n, f)) > 0) {
        n += r;
        if (n == cap)
            b = realloc(b, cap *= 2);
    }
    if (f)
        fclose(f);
    *out = b;
    return n;
}

static void fill_labels(volume *v)
{
    uint16_t *d = v->data;
    for (size_t k = 0; k < v->dim[2]; k++)
        for (size_t j = 0; j < v->dim[1]; j++)
            for (size_t i = 0; i < v->dim[0]; i++)
                d[volume_index(v, i, j, k)] = (uint16_t)((i * 7 + j * 3 + k * 5) % 5);
}

static int same_data(const volume *a, const volume *b)
{
    if (a->type != b->type || memcmp(a->dim, b->dim, sizeof a->dim) != 0)
        return 0;
    size_t es = a->type == VOLUME_FLOAT ? 4 : 2;
    return memcmp(a->data, b->data, volume_count(a) * es) == 0;
}

static int16_t header_short(const unsigned char *h, size_t off)
{
    int16_t x;
    memcpy(&x, h + off, 2);
    return x;
}

static void test_create(void)
{
    volume v;
    sd_error err;
    size_t dim[3] = {4, 5, 6};
    CHECK(volume_create(&v, dim, VOLUME_LABEL, NULL, &err) == SD_OK);
    CHECK(volume_count(&v) == 120);
    CHECK(v.affine[0] == 1 && v.affine[5] == 1 && v.affine[10] == 1 && v.affine[15] == 1 && v.affine[3] == 0);
    CHECK(v.voxel[0] == 1 && v.voxel[1] == 1 && v.voxel[2] == 1);
    int zero = 1;
    for (size_t i = 0; i < 120; i++)
        zero &= ((uint16_t *)v.data)[i] == 0;
    CHECK(zero);
    CHECK(volume_index(&v, 1, 2, 3) == 1 + 4 * (2 + 5 * 3));
    volume_free(&v);
    CHECK(v.data == NULL);
    volume_free(&v);    /* twice is harmless */
    size_t bad[3] = {4, 0, 6};
    CHECK(volume_create(&v, bad, VOLUME_LABEL, NULL, &err) == SD_EDATA);
    size_t huge[3] = {2048, 2048, 1024};
    CHECK(volume_create(&v, huge, VOLUME_LABEL, NULL, &err) == SD_EDATA);
}

static void test_roundtrip(const char *name, int big_labels)
{
    volume v, r;
    sd_error err;
    size_t dim[3] = {9, 7, 5};
    double a[16];
    oblique_affine(a, 1.0);
    CHECK(volume_create(&v, dim, VOLUME_LABEL, a, &err) == SD_OK);
    fill_labels(&v);
    if (big_labels)
        ((uint16_t *)v.data)[3] = 4000, ((uint16_t *)v.data)[60] = 65535;
    const char *path = tmp_path(name);
    CHECK(volume_write(path, &v, &err) == SD_OK);
    CHECK(volume_read(path, &r, &err) == SD_OK);
    if (err.code)
        fprintf(stderr, "%s\n", err.msg);
    CHECK(r.type == VOLUME_LABEL);
    CHECK(same_data(&v, &r));
    CHECK(affine_close(r.affine, a, 1e-6));
    CHECK_NEAR(r.voxel[0], 0.34, 1e-6);
    CHECK_NEAR(r.voxel[1], 0.38, 1e-6);
    CHECK_NEAR(r.voxel[2], 0.52, 1e-6);
    unsigned char *h;
    size_t n = read_file(path, &h);
    CHECK(n >= 352);
    CHECK(header_short(h, 70) == (big_labels ? DT_UINT16 : DT_UINT8));   /* datatype */
    CHECK(header_short(h, 252) == 2 && header_short(h, 254) == 2);       /* qform_code, sform_code */
    CHECK(memcmp(h + 344, "n+1", 4) == 0);
    /* the qform alone gives the same (orthogonal-column) affine */
    h[254] = h[255] = 0;
    double qa[16];
    size_t qd[3];
    CHECK(volume_parse_header(h, n, "qform", qd, qa, &err) == SD_OK);
    CHECK(affine_close(qa, a, 1e-6));
    CHECK(qd[0] == 9 && qd[1] == 7 && qd[2] == 5);
    free(h);
    volume_free(&v);
    volume_free(&r);
}

/* Negative determinant: the qform needs qfac = -1. */
static void test_negative_det(void)
{
    volume v, r;
    sd_error err;
    size_t dim[3] = {6, 5, 4};
    double a[16];
    oblique_affine(a, -1.0);
    CHECK(det3(a) < 0);
    CHECK(volume_create(&v, dim, VOLUME_LABEL, a, &err) == SD_OK);
    fill_labels(&v);
    const char *path = tmp_path("negdet.nii");
    CHECK(volume_write(path, &v, &err) == SD_OK);
    CHECK(volume_read(path, &r, &err) == SD_OK);
    CHECK(affine_close(r.affine, a, 1e-6));
    unsigned char *h;
    size_t n = read_file(path, &h);
    float qfac;
    memcpy(&qfac, h + 76, 4);    /* pixdim[0] */
    CHECK(qfac == -1.0f);
    h[254] = h[255] = 0;
    double qa[16];
    CHECK(volume_parse_header(h, n, "qform", NULL, qa, &err) == SD_OK);
    CHECK(affine_close(qa, a, 1e-6));
    /* neither form: pixdim only */
    h[252] = h[253] = 0;
    CHECK(volume_parse_header(h, n, "pixdim", NULL, qa, &err) == SD_OK);
    CHECK_NEAR(qa[0], 0.34, 1e-6);
    CHECK_NEAR(qa[5], 0.38, 1e-6);
    CHECK_NEAR(qa[10], 0.52, 1e-6);
    CHECK(qa[1] == 0 && qa[3] == 0 && qa[7] == 0 && qa[11] == 0);
    free(h);
    volume_free(&v);
    volume_free(&r);
}

static void test_float(void)
{
    volume v, r;
    sd_error err;
    size_t dim[3] = {5, 4, 3};
    CHECK(volume_create(&v, dim, VOLUME_FLOAT, NULL, &err) == SD_OK);
    float *d = v.data;
    for (size_t i = 0; i < 60; i++)
        d[i] = (float)(i * 0.37 - 3.1);
    const char *path = tmp_path("float.nii.gz");
    CHECK(volume_write(path, &v, &err) == SD_OK);
    CHECK(volume_read(path, &r, &err) == SD_OK);
    CHECK(r.type == VOLUME_FLOAT);
    CHECK(same_data(&v, &r));
    unsigned char *h;
    read_file(path, &h);
    CHECK(header_short(h, 70) == DT_FLOAT32);
    free(h);
    volume_free(&r);
    /* a NaN, then an infinity, in the float data: an error naming the
     * voxel (libnifti's loader would read them as 0) */
    const char *raw_path = tmp_path("float-nan.nii");
    CHECK(volume_write(raw_path, &v, &err) == SD_OK);
    unsigned char *b;
    size_t n = read_raw(raw_path, &b);
    float off;
    memcpy(&off, b + 108, 4);                   /* vox_offset */
    float bad[2] = {NAN, -INFINITY};
    const char *want[2] = {"non-finite value (nan) at voxel (2, 3, 1)", "non-finite value (inf) at voxel (2, 3, 1)"};
    for (int k = 0; k < 2; k++) {
        memcpy(b + (size_t)off + 4 * (2 + 5 * (3 + 4 * 1)), &bad[k], 4);
        FILE *f = fopen(raw_path, "wb");
        CHECK(f && fwrite(b, 1, n, f) == n);
        fclose(f);
        CHECK(volume_read(raw_path, &r, &err) == SD_EDATA);
        CHECK(strstr(err.msg, want[k]) != NULL && strstr(err.msg, "float-nan.nii: ") != NULL);
        CHECK(r.data == NULL);
    }
    free(b);
    volume_free(&v);
}

static void test_deterministic(void)
{
    volume v;
    sd_error err;
    size_t dim[3] = {20, 18, 16};
    double a[16];
    oblique_affine(a, 1.0);
    CHECK(volume_create(&v, dim, VOLUME_LABEL, a, &err) == SD_OK);
    fill_labels(&v);
    const char *p1 = tmp_path("det1.nii.gz"), *p2 = tmp_path("det2.nii.gz");
    CHECK(volume_write(p1, &v, &err) == SD_OK);
    sleep(1);   /* a timestamp would differ now */
    CHECK(volume_write(p2, &v, &err) == SD_OK);
    unsigned char *b1, *b2;
    size_t n1 = read_raw(p1, &b1), n2 = read_raw(p2, &b2);
    CHECK(n1 == n2 && n1 > 10 && memcmp(b1, b2, n1) == 0);
    CHECK(b1[0] == 0x1f && b1[1] == 0x8b);
    CHECK(b1[4] == 0 && b1[5] == 0 && b1[6] == 0 && b1[7] == 0);   /* gzip MTIME */
    CHECK((b1[3] & 0x08) == 0);                                    /* no file name */
    free(b1);
    free(b2);
    /* no temporary file left beside the outputs */
    char cmd[8192];
    snprintf(cmd, sizeof cmd, "ls -a '%s' | grep -q '^\\.tmp-'", tmpdir);
    CHECK(system(cmd) != 0);
    volume_free(&v);
}

static void test_bad_headers(void)
{
    volume v;
    sd_error err;
    size_t dim[3] = {4, 3, 2};
    CHECK(volume_create(&v, dim, VOLUME_LABEL, NULL, &err) == SD_OK);
    const char *path = tmp_path("hdr.nii");
    CHECK(volume_write(path, &v, &err) == SD_OK);
    volume_free(&v);
    unsigned char *h0;
    size_t n = read_raw(path, &h0);
    unsigned char h[600];
    CHECK(n <= sizeof h);
    size_t d[3];
    double a[16];
#define RESET() memcpy(h, h0, n)
#define SET16(off, val) do { int16_t x_ = (int16_t)(val); memcpy(h + (off), &x_, 2); } while (0)
#define SETF(off, val) do { float x_ = (float)(val); memcpy(h + (off), &x_, 4); } while (0)
    RESET();
    CHECK(volume_parse_header(h, n, "ok", d, a, &err) == SD_OK);
    CHECK(d[0] == 4 && d[1] == 3 && d[2] == 2);
    CHECK(volume_parse_header(h, 0, "empty", d, a, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "empty:") == err.msg);
    CHECK(volume_parse_header(h, 200, "short", d, a, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "truncated") != NULL);
    RESET(); SET16(46, 0);                      /* dim[3] = 0 */
    CHECK(volume_parse_header(h, n, "zero", d, a, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "dimension 3") != NULL);
    RESET(); SET16(44, -3);                     /* dim[2] < 0 */
    CHECK(volume_parse_header(h, n, "neg", d, a, &err) == SD_EDATA);
    RESET(); SET16(40, 0);                      /* dim[0] = 0 */
    CHECK(volume_parse_header(h, n, "dim0", d, a, &err) == SD_EDATA);
    RESET(); SET16(40, 4); SET16(48, 1);        /* 4-D, t = 1: fine */
    CHECK(volume_parse_header(h, n, "t1", d, a, &err) == SD_OK);
    RESET(); SET16(40, 4); SET16(48, 2);        /* 4-D, t = 2 */
    CHECK(volume_parse_header(h, n, "t2", d, a, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "dim[4] = 2") != NULL);
    RESET(); SET16(42, 32000); SET16(44, 32000); SET16(46, 32000);
    CHECK(volume_parse_header(h, n, "huge", d, a, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "absurd") != NULL);
    RESET(); SET16(70, DT_COMPLEX64);
    CHECK(volume_parse_header(h, n, "cplx", d, a, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "COMPLEX64") != NULL);
    RESET(); SET16(70, DT_RGB24);
    CHECK(volume_parse_header(h, n, "rgb", d, a, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "RGB24") != NULL);
    RESET(); SET16(70, 77);
    CHECK(volume_parse_header(h, n, "dt77", d, a, &err) == SD_EDATA);
    RESET(); SETF(280, NAN);                    /* srow_x[0] */
    CHECK(volume_parse_header(h, n, "nan", d, a, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "non-finite") != NULL);
    RESET(); SETF(80, INFINITY);                /* pixdim[1] */
    CHECK(volume_parse_header(h, n, "inf", d, a, &err) == SD_EDATA);
    RESET(); SETF(280, 0); SETF(284, 0); SETF(288, 0);     /* singular sform */
    CHECK(volume_parse_header(h, n, "sing", d, a, &err) == SD_EDATA);
    RESET(); SETF(108, 100);                    /* vox_offset inside the header */
    CHECK(volume_parse_header(h, n, "off", d, a, &err) == SD_EDATA);
    RESET(); memcpy(h + 344, "ni1", 4);
    CHECK(volume_parse_header(h, n, "pair", d, a, &err) == SD_EDATA);
    RESET(); memcpy(h + 344, "xyz", 4);
    CHECK(volume_parse_header(h, n, "magic", d, a, &err) == SD_EDATA);
    RESET(); h[0] = 0x1f; h[1] = 0x8b;
    CHECK(volume_parse_header(h, n, "gz", d, a, &err) == SD_EDATA);
    /* byte-swapped header: same result */
    RESET();
    nifti_1_header sw;
    memcpy(&sw, h, sizeof sw);
    nifti_swap_as_nifti1(&sw);
    memcpy(h, &sw, sizeof sw);
    CHECK(h[0] == 0 && h[3] == 0x5c);           /* 348 big-endian */
    size_t d2[3];
    double a2[16];
    CHECK(volume_parse_header(h, n, "swapped", d2, a2, &err) == SD_OK);
    CHECK(d2[0] == 4 && d2[1] == 3 && d2[2] == 2 && memcmp(a, a2, sizeof a) == 0);
    free(h0);

    /* files */
    CHECK(volume_read(tmp_path("missing.nii"), &v, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "missing.nii:") != NULL && strchr(err.msg, '\n') == NULL);
    CHECK(truncate(path, 360) == 0);
    CHECK(volume_read(path, &v, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "truncated") != NULL);
    CHECK(v.data == NULL);
    /* truncated inside the compressed data */
    size_t bd[3] = {40, 40, 40};
    CHECK(volume_create(&v, bd, VOLUME_LABEL, NULL, &err) == SD_OK);
    uint32_t x = 12345;
    for (size_t i = 0; i < volume_count(&v); i++) {
        x = x * 1103515245u + 12345u;
        ((uint16_t *)v.data)[i] = (uint16_t)((x >> 16) % 200);
    }
    const char *gzp = tmp_path("trunc.nii.gz");
    CHECK(volume_write(gzp, &v, &err) == SD_OK);
    volume_free(&v);
    unsigned char *g;
    size_t gn = read_raw(gzp, &g);
    CHECK(gn > 2000);
    FILE *f = fopen(gzp, "wb");
    fwrite(g, 1, gn / 2, f);
    fclose(f);
    free(g);
    CHECK(volume_read(gzp, &v, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "trunc.nii.gz:") != NULL);
    CHECK(v.data == NULL);
}

/* A non-integral or out-of-range label in integer data. */
static void test_bad_labels(void)
{
    volume v;
    sd_error err;
    size_t dim[3] = {3, 3, 3};
    CHECK(volume_create(&v, dim, VOLUME_LABEL, NULL, &err) == SD_OK);
    ((uint16_t *)v.data)[5] = 3;
    const char *path = tmp_path("slope.nii");
    CHECK(volume_write(path, &v, &err) == SD_OK);
    volume_free(&v);
    unsigned char *h;
    size_t n = read_raw(path, &h);
    float slope = 0.5f;
    memcpy(h + 112, &slope, 4);      /* scl_slope: 3 -> 1.5 */
    FILE *f = fopen(path, "wb");
    fwrite(h, 1, n, f);
    fclose(f);
    CHECK(volume_read(path, &v, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "non-integral") != NULL);
    float inter = -2.0f;
    slope = 1.0f;
    memcpy(h + 112, &slope, 4);
    memcpy(h + 116, &inter, 4);     /* 0 -> -2 */
    f = fopen(path, "wb");
    fwrite(h, 1, n, f);
    fclose(f);
    CHECK(volume_read(path, &v, &err) == SD_EDATA);
    CHECK(strstr(err.msg, "outside") != NULL);
    slope = 2.0f;
    inter = 1.0f;
    memcpy(h + 112, &slope, 4);
    memcpy(h + 116, &inter, 4);     /* 0 -> 1, 3 -> 7 */
    f = fopen(path, "wb");
    fwrite(h, 1, n, f);
    fclose(f);
    CHECK(volume_read(path, &v, &err) == SD_OK);
    CHECK(((uint16_t *)v.data)[5] == 7 && ((uint16_t *)v.data)[0] == 1);
    volume_free(&v);
    free(h);
}

static void test_keep_largest(void)
{
    volume v;
    sd_error err;
    size_t dim[3] = {12, 11, 10};
    CHECK(volume_create(&v, dim, VOLUME_LABEL, NULL, &err) == SD_OK);
    uint16_t *d = v.data;
    /* main body: 4x3x3 = 36 voxels of label 2, at the volume's edge */
    for (size_t k = 0; k < 3; k++)
        for (size_t j = 2; j < 5; j++)
            for (size_t i = 0; i < 4; i++)
                d[volume_index(&v, i, j, k)] = 2;
    /* an island of 5 in a line */
    for (size_t i = 5; i < 10; i++)
        d[volume_index(&v, i, 9, 8)] = 2;
    /* one voxel touching the body only at a corner: not 6-connected */
    d[volume_index(&v, 4, 5, 3)] = 2;
    /* two voxels touching only along an edge: not 6-connected */
    d[volume_index(&v, 4, 1, 1)] = 2;
    d[volume_index(&v, 4, 1, 2)] = 2;
    /* another label, touching the body: untouched */
    d[volume_index(&v, 0, 5, 0)] = 7;
    d[volume_index(&v, 11, 10, 9)] = 7;
    volume_lcc_report rep;
    CHECK(volume_keep_largest(&v, 2, &rep, &err) == SD_OK);
    CHECK(rep.components == 4);
    CHECK(rep.kept_voxels == 36);
    CHECK(rep.dropped_voxels == 8);
    CHECK(rep.dropped_components == 3);
    size_t counts[8];
    volume_label_counts(&v, counts, 7);
    CHECK(counts[2] == 36 && counts[7] == 2);
    CHECK(counts[0] == volume_count(&v) - 38);
    CHECK(d[volume_index(&v, 3, 4, 2)] == 2 && d[volume_index(&v, 4, 5, 3)] == 0);
    /* a label that is absent */
    CHECK(volume_keep_largest(&v, 5, &rep, &err) == SD_OK);
    CHECK(rep.components == 0 && rep.kept_voxels == 0 && rep.dropped_voxels == 0);
    /* again: nothing more to drop */
    CHECK(volume_keep_largest(&v, 2, &rep, &err) == SD_OK);
    CHECK(rep.components == 1 && rep.dropped_voxels == 0 && rep.dropped_components == 0);
    /* extraction */
    volume e;
    CHECK(volume_extract_label(&v, 7, &e, &err) == SD_OK);
    volume_label_counts(&e, counts, 1);
    CHECK(counts[1] == 2 && ((uint16_t *)e.data)[volume_index(&e, 0, 5, 0)] == 1);
    volume_free(&e);
    volume_free(&v);

    /* a large single component (a full volume) exercises the queue */
    size_t big[3] = {64, 64, 64};
    CHECK(volume_create(&v, big, VOLUME_LABEL, NULL, &err) == SD_OK);
    for (size_t i = 0; i < volume_count(&v); i++)
        ((uint16_t *)v.data)[i] = 1;
    ((uint16_t *)v.data)[volume_index(&v, 10, 10, 10)] = 0;
    CHECK(volume_keep_largest(&v, 1, &rep, &err) == SD_OK);
    CHECK(rep.components == 1 && rep.kept_voxels == 64 * 64 * 64 - 1);
    volume_free(&v);
}

static void test_pad(void)
{
    volume v, p;
    sd_error err;
    size_t dim[3] = {5, 4, 3};
    double a[16];
    oblique_affine(a, 1.0);
    CHECK(volume_create(&v, dim, VOLUME_LABEL, a, &err) == SD_OK);
    fill_labels(&v);
    CHECK(volume_pad(&v, 2, &p, &err) == SD_OK);
    CHECK(p.dim[0] == 9 && p.dim[1] == 8 && p.dim[2] == 7);
    int same = 1;
    double maxd = 0;
    for (size_t k = 0; k < 3; k++)
        for (size_t j = 0; j < 4; j++)
            for (size_t i = 0; i < 5; i++) {
                same &= ((uint16_t *)v.data)[volume_index(&v, i, j, k)] ==
                        ((uint16_t *)p.data)[volume_index(&p, i + 2, j + 2, k + 2)];
                double x[3], y[3];
                volume_to_mm(&v, (double)i, (double)j, (double)k, x);
                volume_to_mm(&p, (double)i + 2, (double)j + 2, (double)k + 2, y);
                for (int c = 0; c < 3; c++)
                    maxd = fmax(maxd, fabs(x[c] - y[c]));
            }
    CHECK(same);
    CHECK(maxd < 1e-12);
    size_t counts[5], c2[5];
    volume_label_counts(&v, counts, 4);
    volume_label_counts(&p, c2, 4);
    CHECK(c2[0] == counts[0] + (9 * 8 * 7 - 60));
    for (int l = 1; l < 5; l++)
        CHECK(c2[l] == counts[l]);
    CHECK(p.voxel[0] == v.voxel[0] && p.voxel[2] == v.voxel[2]);
    volume_free(&p);
    volume_free(&v);
}

static void test_mirror(void)
{
    volume v, m;
    sd_error err;
    size_t dim[3] = {7, 4, 3};
    double a[16];
    oblique_affine(a, 1.0);
    CHECK(volume_create(&v, dim, VOLUME_LABEL, a, &err) == SD_OK);
    CHECK(volume_create(&m, dim, VOLUME_LABEL, a, &err) == SD_OK);
    fill_labels(&v);
    memcpy(m.data, v.data, volume_count(&v) * 2);
    CHECK(volume_mirror(&m, &err) == SD_OK);
    CHECK(det3(m.affine) > 0);
    CHECK_NEAR(det3(m.affine), det3(a), 1e-12);
    int same = 1;
    double maxd = 0;
    for (size_t k = 0; k < 3; k++)
        for (size_t j = 0; j < 4; j++)
            for (size_t i = 0; i < 7; i++) {
                same &= ((uint16_t *)v.data)[volume_index(&v, i, j, k)] ==
                        ((uint16_t *)m.data)[volume_index(&m, 6 - i, j, k)];
                double x[3], y[3];
                volume_to_mm(&v, (double)i, (double)j, (double)k, x);
                volume_to_mm(&m, (double)(6 - i), (double)j, (double)k, y);
                maxd = fmax(maxd, fabs(y[0] + x[0]));
                maxd = fmax(maxd, fabs(y[1] - x[1]));
                maxd = fmax(maxd, fabs(y[2] - x[2]));
            }
    CHECK(same);
    CHECK(maxd < 1e-12);
    CHECK(volume_mirror(&m, &err) == SD_OK);
    CHECK(same_data(&v, &m));
    CHECK(affine_close(m.affine, a, 1e-14));
    /* float volumes too */
    volume f;
    CHECK(volume_create(&f, dim, VOLUME_FLOAT, a, &err) == SD_OK);
    ((float *)f.data)[0] = 2.5f;
    CHECK(volume_mirror(&f, &err) == SD_OK);
    CHECK(((float *)f.data)[6] == 2.5f && ((float *)f.data)[0] == 0.0f);
    volume_free(&f);
    volume_free(&m);
    volume_free(&v);
}

static void test_to_from_mm(void)
{
    volume v;
    sd_error err;
    size_t dim[3] = {3, 3, 3};
    double a[16];
    oblique_affine(a, -1.0);
    CHECK(volume_create(&v, dim, VOLUME_FLOAT, a, &err) == SD_OK);
    double maxd = 0;
    for (int t = 0; t < 50; t++) {
        double ijk[3] = {t * 0.37 - 4, t * 1.3 - 20, 7 - t * 0.11}, x[3], back[3];
        volume_to_mm(&v, ijk[0], ijk[1], ijk[2], x);
        volume_from_mm(&v, x, back);
        for (int c = 0; c < 3; c++)
            maxd = fmax(maxd, fabs(back[c] - ijk[c]));
    }
    CHECK(maxd < 1e-10);
    double o[3];
    volume_to_mm(&v, 0, 0, 0, o);
    CHECK(o[0] == a[3] && o[1] == a[7] && o[2] == a[11]);
    volume_free(&v);
}

int main(void)
{
    const char *base = getenv("SADDLE_TMP");
    snprintf(tmpdir, sizeof tmpdir, "%.1900s/test_volume-%ld", base ? base : "/tmp", (long)getpid());
    char cmd[8192];
    snprintf(cmd, sizeof cmd, "rm -rf '%s' && mkdir -p '%s'", tmpdir, tmpdir);
    if (system(cmd) != 0)
        return 1;
    test_create();
    test_roundtrip("labels.nii", 0);
    test_roundtrip("labels.nii.gz", 0);
    test_roundtrip("labels16.nii", 1);
    test_roundtrip("labels16.nii.gz", 1);
    test_negative_det();
    test_float();
    test_deterministic();
    test_bad_headers();
    test_bad_labels();
    test_keep_largest();
    test_pad();
    test_mirror();
    test_to_from_mm();
    int rc = check_done("test_volume");
    if (rc == 0) {
        snprintf(cmd, sizeof cmd, "rm -rf '%s'", tmpdir);
        if (system(cmd) != 0)
            rc = 1;
    }
    return rc;
}
