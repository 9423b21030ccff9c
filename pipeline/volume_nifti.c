/* NIfTI-1 / NIfTI-2 input and output through libnifti2 (nifti2_io).
 *
 * Reading validates the header ourselves first (volume_parse_header, the
 * same code the fuzz target drives), so that libnifti only ever sees a
 * header we accept, then lets libnifti read the header too and cross-checks
 * what it made of it. The image data are read here, once (libnifti's loader
 * would turn NaN and infinity in float data into 0 without a word, and a
 * non-finite voxel must be an error). libnifti's own messages are silenced
 * (debug level 0); every failure becomes one line "<path>: <what>". */
#include "volume.h"

#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <zlib.h>

#include <nifti2_io.h>

#include "atomic.h"

#define VOLUME_MAX_VOXELS ((int64_t)1 << 31)
#define NIFTI2_HDR_SIZE 540
#define NIFTI1_HDR_SIZE 348

_Static_assert(sizeof(nifti_1_header) == NIFTI1_HDR_SIZE, "nifti_1_header must be 348 bytes");
_Static_assert(sizeof(nifti_2_header) == NIFTI2_HDR_SIZE, "nifti_2_header must be 540 bytes");

/* What we take from a header, whatever its version and byte order. */
typedef struct {
    int version;            /* 1 or 2 */
    int swapped;
    int64_t dim[8];
    double pixdim[8];
    int datatype;
    double vox_offset;
    double scl_slope, scl_inter;
    int qform_code, sform_code;
    double quatern[3], qoffset[3];
    double srow[3][4];
} nii_header;

/* The result of validation. */
typedef struct {
    size_t dim[3];
    int64_t nvox;           /* over all dimensions (the extra ones are 1) */
    double affine[16];
    volume_type type;
    int nbyper;
    int64_t offset;
} nii_layout;

static uint32_t bswap32(uint32_t x)
{
    return (x >> 24) | ((x >> 8) & 0xff00u) | ((x << 8) & 0xff0000u) | (x << 24);
}

static int ends_with(const char *s, const char *suffix)
{
    size_t n = strlen(s), m = strlen(suffix);
    return n >= m && strcmp(s + n - m, suffix) == 0;
}

/* ---- header decoding -------------------------------------------------- */

static sd_status decode_header(const unsigned char *buf, size_t n, const char *name, nii_header *h, sd_error *err)
{
    memset(h, 0, sizeof *h);
    if (n == 0)
        return sd_fail(err, SD_EDATA, "%s: empty file", name);
    if (n >= 2 && buf[0] == 0x1f && buf[1] == 0x8b)
        return sd_fail(err, SD_EDATA, "%s: gzip-compressed data where a NIfTI header was expected "
                                      "(a compressed file must be named .nii.gz)", name);
    if (n < 4)
        return sd_fail(err, SD_EDATA, "%s: not a NIfTI file (only %zu bytes)", name, n);
    uint32_t size;
    memcpy(&size, buf, 4);
    int swapped = 0;
    if (size != NIFTI1_HDR_SIZE && size != NIFTI2_HDR_SIZE) {
        size = bswap32(size);
        swapped = 1;
    }
    if (size == NIFTI1_HDR_SIZE) {
        if (n < NIFTI1_HDR_SIZE)
            return sd_fail(err, SD_EDATA, "%s: truncated NIfTI-1 header (%zu of 348 bytes)", name, n);
        nifti_1_header h1;
        memcpy(&h1, buf, sizeof h1);
        if (memcmp(h1.magic, "ni1", 4) == 0)
            return sd_fail(err, SD_EDATA, "%s: two-file NIfTI-1 (.hdr/.img) is not supported; "
                                          "convert to a single .nii or .nii.gz", name);
        if (memcmp(h1.magic, "n+1", 4) != 0)
            return sd_fail(err, SD_EDATA, "%s: not a NIfTI-1 file (bad magic; ANALYZE 7.5 is not supported)", name);
        if (swapped)
            nifti_swap_as_nifti1(&h1);
        h->version = 1;
        h->swapped = swapped;
        for (int i = 0; i < 8; i++) {
            h->dim[i] = h1.dim[i];
            h->pixdim[i] = h1.pixdim[i];
        }
        h->datatype = h1.datatype;
        h->vox_offset = h1.vox_offset;
        h->scl_slope = h1.scl_slope;
        h->scl_inter = h1.scl_inter;
        h->qform_code = h1.qform_code;
        h->sform_code = h1.sform_code;
        h->quatern[0] = h1.quatern_b;
        h->quatern[1] = h1.quatern_c;
        h->quatern[2] = h1.quatern_d;
        h->qoffset[0] = h1.qoffset_x;
        h->qoffset[1] = h1.qoffset_y;
        h->qoffset[2] = h1.qoffset_z;
        for (int c = 0; c < 4; c++) {
            h->srow[0][c] = h1.srow_x[c];
            h->srow[1][c] = h1.srow_y[c];
            h->srow[2][c] = h1.srow_z[c];
        }
        return SD_OK;
    }
    if (size == NIFTI2_HDR_SIZE) {
        if (n < NIFTI2_HDR_SIZE)
            return sd_fail(err, SD_EDATA, "%s: truncated NIfTI-2 header (%zu of 540 bytes)", name, n);
        nifti_2_header h2;
        memcpy(&h2, buf, sizeof h2);
        if (memcmp(h2.magic, "ni2", 4) == 0)
            return sd_fail(err, SD_EDATA, "%s: two-file NIfTI-2 (.hdr/.img) is not supported; "
                                          "convert to a single .nii or .nii.gz", name);
        if (memcmp(h2.magic, "n+2\0\r\n\032\n", 8) != 0)
            return sd_fail(err, SD_EDATA, "%s: not a NIfTI-2 file (bad magic)", name);
        if (swapped)
            nifti_swap_as_nifti2(&h2);
        h->version = 2;
        h->swapped = swapped;
        for (int i = 0; i < 8; i++) {
            h->dim[i] = h2.dim[i];
            h->pixdim[i] = h2.pixdim[i];
        }
        h->datatype = h2.datatype;
        h->vox_offset = (double)h2.vox_offset;
        h->scl_slope = h2.scl_slope;
        h->scl_inter = h2.scl_inter;
        h->qform_code = h2.qform_code;
        h->sform_code = h2.sform_code;
        h->quatern[0] = h2.quatern_b;
        h->quatern[1] = h2.quatern_c;
        h->quatern[2] = h2.quatern_d;
        h->qoffset[0] = h2.qoffset_x;
        h->qoffset[1] = h2.qoffset_y;
        h->qoffset[2] = h2.qoffset_z;
        for (int c = 0; c < 4; c++) {
            h->srow[0][c] = h2.srow_x[c];
            h->srow[1][c] = h2.srow_y[c];
            h->srow[2][c] = h2.srow_z[c];
        }
        return SD_OK;
    }
    return sd_fail(err, SD_EDATA, "%s: not a NIfTI file (header size field is neither 348 nor 540)", name);
}

/* ---- header validation ------------------------------------------------ */

static const char *datatype_name(int dt)
{
    switch (dt) {
    case DT_BINARY: return "BINARY (1 bit)";
    case DT_COMPLEX64: return "COMPLEX64";
    case DT_COMPLEX128: return "COMPLEX128";
    case DT_COMPLEX256: return "COMPLEX256";
    case DT_RGB24: return "RGB24";
    case DT_RGBA32: return "RGBA32";
    case DT_FLOAT128: return "FLOAT128";
    case DT_UNKNOWN: return "UNKNOWN (0)";
    default: return NULL;
    }
}

/* Returns the bytes per voxel, 0 if unsupported; sets *type. */
static int datatype_info(int dt, volume_type *type)
{
    *type = VOLUME_LABEL;
    switch (dt) {
    case DT_UINT8: case DT_INT8: return 1;
    case DT_INT16: case DT_UINT16: return 2;
    case DT_INT32: case DT_UINT32: return 4;
    case DT_INT64: case DT_UINT64: return 8;
    case DT_FLOAT32: *type = VOLUME_FLOAT; return 4;
    case DT_FLOAT64: *type = VOLUME_FLOAT; return 8;
    default: return 0;
    }
}

static int all_finite(const double *x, int n)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i]))
            return 0;
    return 1;
}

/* NIfTI method 2: the qform from quaternion, pixdim and qfac. */
static sd_status qform_affine(const nii_header *h, const char *name, double a[16], sd_error *err)
{
    double b = h->quatern[0], c = h->quatern[1], d = h->quatern[2];
    if (!all_finite(h->quatern, 3) || !all_finite(h->qoffset, 3))
        return sd_fail(err, SD_EDATA, "%s: non-finite qform (quaternion or offset)", name);
    double dx = h->pixdim[1], dy = h->pixdim[2], dz = h->pixdim[3];
    if (!(dx > 0.0 && dy > 0.0 && dz > 0.0))
        return sd_fail(err, SD_EDATA, "%s: qform with non-positive voxel size pixdim = (%g, %g, %g)", name, dx, dy, dz);
    double s2 = b * b + c * c + d * d;
    if (s2 > 1.0 + 1e-6)
        return sd_fail(err, SD_EDATA, "%s: qform quaternion (%g, %g, %g) has norm > 1", name, b, c, d);
    double aq = 1.0 - s2;
    if (aq < 1e-7) {     /* 180 degree rotation: renormalise (b, c, d) as libnifti does */
        double s = 1.0 / sqrt(s2);
        b *= s;
        c *= s;
        d *= s;
        aq = 0.0;
    } else {
        aq = sqrt(aq);
    }
    double qfac = h->pixdim[0] < 0.0 ? -1.0 : 1.0;
    double r[3][3] = {
        {aq * aq + b * b - c * c - d * d, 2.0 * (b * c - aq * d), 2.0 * (b * d + aq * c)},
        {2.0 * (b * c + aq * d), aq * aq + c * c - b * b - d * d, 2.0 * (c * d - aq * b)},
        {2.0 * (b * d - aq * c), 2.0 * (c * d + aq * b), aq * aq + d * d - c * c - b * b},
    };
    for (int i = 0; i < 3; i++) {
        a[4 * i + 0] = r[i][0] * dx;
        a[4 * i + 1] = r[i][1] * dy;
        a[4 * i + 2] = r[i][2] * dz * qfac;
        a[4 * i + 3] = h->qoffset[i];
    }
    return SD_OK;
}

static sd_status validate_header(const nii_header *h, const char *name, nii_layout *out, sd_error *err)
{
    memset(out, 0, sizeof *out);
    int64_t nd = h->dim[0];
    if (nd < 1 || nd > 7)
        return sd_fail(err, SD_EDATA, "%s: bad number of dimensions dim[0] = %lld (must be 1..7)", name, (long long)nd);
    for (int i = 1; i <= nd; i++)
        if (h->dim[i] <= 0)
            return sd_fail(err, SD_EDATA, "%s: dimension %d has size %lld (must be positive)", name, i,
                           (long long)h->dim[i]);
    for (int i = 4; i <= nd; i++)
        if (h->dim[i] != 1)
            return sd_fail(err, SD_EDATA, "%s: %d-D image with dim[%d] = %lld; only 3-D volumes "
                                          "(or 4-D with a single volume) are supported",
                           name, (int)nd, i, (long long)h->dim[i]);
    int64_t nvox = 1;
    for (int i = 1; i <= 3; i++) {
        int64_t d = i <= nd ? h->dim[i] : 1;
        if (d > VOLUME_MAX_VOXELS || nvox > VOLUME_MAX_VOXELS / d)
            return sd_fail(err, SD_EDATA, "%s: absurd size %lld x %lld x %lld (more than 2^31 voxels)", name,
                           (long long)h->dim[1], (long long)(nd >= 2 ? h->dim[2] : 1),
                           (long long)(nd >= 3 ? h->dim[3] : 1));
        nvox *= d;
        out->dim[i - 1] = (size_t)d;
    }
    out->nvox = nvox;

    int nbyper = datatype_info(h->datatype, &out->type);
    if (nbyper == 0) {
        const char *dn = datatype_name(h->datatype);
        if (dn)
            return sd_fail(err, SD_EDATA, "%s: unsupported datatype %s (code %d); expected integer labels "
                                          "or float32/float64 values", name, dn, h->datatype);
        return sd_fail(err, SD_EDATA, "%s: unknown datatype code %d", name, h->datatype);
    }
    out->nbyper = nbyper;

    double minoff = h->version == 1 ? 352.0 : 544.0;
    if (!isfinite(h->vox_offset) || h->vox_offset != floor(h->vox_offset))
        return sd_fail(err, SD_EDATA, "%s: bad data offset vox_offset = %g", name, h->vox_offset);
    if (h->vox_offset < minoff || h->vox_offset > 1e15)
        return sd_fail(err, SD_EDATA, "%s: data offset vox_offset = %.0f out of range (at least %.0f)", name,
                       h->vox_offset, minoff);
    out->offset = (int64_t)h->vox_offset;

    for (int i = 0; i <= 3; i++)
        if (!isfinite(h->pixdim[i]))
            return sd_fail(err, SD_EDATA, "%s: non-finite pixdim[%d]", name, i);

    double *a = out->affine;
    memset(a, 0, 16 * sizeof *a);
    a[15] = 1.0;
    const char *which;
    if (h->sform_code > 0) {
        which = "sform";
        for (int r = 0; r < 3; r++)
            for (int c = 0; c < 4; c++)
                a[4 * r + c] = h->srow[r][c];
    } else if (h->qform_code > 0) {
        which = "qform";
        sd_status s = qform_affine(h, name, a, err);
        if (s)
            return s;
    } else {
        which = "pixdim";
        for (int i = 0; i < 3; i++)
            a[5 * i] = fabs(h->pixdim[i + 1]);
    }
    if (!all_finite(a, 16))
        return sd_fail(err, SD_EDATA, "%s: non-finite affine (%s)", name, which);
    double n[3];
    for (int c = 0; c < 3; c++)
        n[c] = sqrt(a[c] * a[c] + a[4 + c] * a[4 + c] + a[8 + c] * a[8 + c]);
    double det = a[0] * (a[5] * a[10] - a[6] * a[9]) - a[1] * (a[4] * a[10] - a[6] * a[8]) +
                 a[2] * (a[4] * a[9] - a[5] * a[8]);
    if (!(n[0] > 0.0 && n[1] > 0.0 && n[2] > 0.0) || !isfinite(det) || !(fabs(det) > 1e-9 * n[0] * n[1] * n[2]))
        return sd_fail(err, SD_EDATA, "%s: singular voxel-to-mm affine (%s; voxel size %g x %g x %g)", name, which,
                       n[0], n[1], n[2]);
    return SD_OK;
}

sd_status volume_parse_header(const void *data, size_t size, const char *name, size_t dim_out[3],
                              double affine_out[16], sd_error *err)
{
    nii_header h;
    nii_layout lay;
    sd_status s = decode_header(data, size, name, &h, err);
    if (s)
        return s;
    s = validate_header(&h, name, &lay, err);
    if (s)
        return s;
    if (dim_out)
        memcpy(dim_out, lay.dim, sizeof lay.dim);
    if (affine_out)
        memcpy(affine_out, lay.affine, sizeof lay.affine);
    return SD_OK;
}

/* ---- data conversion -------------------------------------------------- */

static void voxel_ijk(const nii_layout *lay, size_t idx, size_t ijk[3])
{
    ijk[0] = idx % lay->dim[0];
    ijk[1] = (idx / lay->dim[0]) % lay->dim[1];
    ijk[2] = idx / (lay->dim[0] * lay->dim[1]);
}

#define SAMPLE_CASE(DT, CTYPE) \
    case DT: return (double)((const CTYPE *)data)[i];

static double sample(const void *data, int dt, size_t i)
{
    switch (dt) {
    SAMPLE_CASE(DT_UINT8, uint8_t)
    SAMPLE_CASE(DT_INT8, int8_t)
    SAMPLE_CASE(DT_INT16, int16_t)
    SAMPLE_CASE(DT_UINT16, uint16_t)
    SAMPLE_CASE(DT_INT32, int32_t)
    SAMPLE_CASE(DT_UINT32, uint32_t)
    SAMPLE_CASE(DT_INT64, int64_t)
    SAMPLE_CASE(DT_UINT64, uint64_t)
    SAMPLE_CASE(DT_FLOAT32, float)
    SAMPLE_CASE(DT_FLOAT64, double)
    default: return NAN;
    }
}

static sd_status convert_data(const nii_header *h, const nii_layout *lay, const void *raw, const char *path,
                              volume *v, sd_error *err)
{
    /* scl_slope 0 or non-finite means "no scaling" (NIfTI-1; nibabel agrees). */
    double slope = h->scl_slope, inter = h->scl_inter;
    int scaled = isfinite(slope) && slope != 0.0;
    if (!scaled) {
        slope = 1.0;
        inter = 0.0;
    } else if (!isfinite(inter)) {
        inter = 0.0;
    }
    if (slope == 1.0 && inter == 0.0)
        scaled = 0;
    size_t n = (size_t)lay->nvox;
    if (lay->type == VOLUME_LABEL) {
        uint16_t *o = v->data;
        if (!scaled && (h->datatype == DT_UINT8 || h->datatype == DT_UINT16)) {
            if (h->datatype == DT_UINT16) {
                memcpy(o, raw, n * sizeof *o);
            } else {
                const uint8_t *r = raw;
                for (size_t i = 0; i < n; i++)
                    o[i] = r[i];
            }
            return SD_OK;
        }
        for (size_t i = 0; i < n; i++) {
            double x = sample(raw, h->datatype, i);
            if (!isfinite(x)) {
                size_t ijk[3];
                voxel_ijk(lay, i, ijk);
                return sd_fail(err, SD_EDATA, "%s: non-finite value (%s) at voxel (%zu, %zu, %zu)", path,
                               isnan(x) ? "nan" : "inf", ijk[0], ijk[1], ijk[2]);
            }
            if (h->datatype == DT_INT64)     /* exact range check before rounding to double */
                x = ((const int64_t *)raw)[i] > 65535 ? 65536.0 : x;
            else if (h->datatype == DT_UINT64)
                x = ((const uint64_t *)raw)[i] > 65535 ? 65536.0 : x;
            x = x * slope + inter;
            if (!(x == floor(x)) || x < 0.0 || x > 65535.0) {
                size_t ijk[3];
                voxel_ijk(lay, i, ijk);
                if (x == floor(x))
                    return sd_fail(err, SD_EDATA, "%s: label value %.17g at voxel (%zu, %zu, %zu) is outside "
                                                  "[0, 65535]", path, x, ijk[0], ijk[1], ijk[2]);
                return sd_fail(err, SD_EDATA, "%s: non-integral label value %.17g at voxel (%zu, %zu, %zu)", path, x,
                               ijk[0], ijk[1], ijk[2]);
            }
            o[i] = (uint16_t)x;
        }
        return SD_OK;
    }
    float *o = v->data;
    for (size_t i = 0; i < n; i++) {
        double x0 = sample(raw, h->datatype, i), x = x0 * slope + inter;
        if (!isfinite(x) || fabs(x) > FLT_MAX) {
            size_t ijk[3];
            voxel_ijk(lay, i, ijk);
            if (!isfinite(x0))
                return sd_fail(err, SD_EDATA, "%s: non-finite value (%s) at voxel (%zu, %zu, %zu)", path,
                               isnan(x0) ? "nan" : "inf", ijk[0], ijk[1], ijk[2]);
            return sd_fail(err, SD_EDATA, "%s: %s value %g at voxel (%zu, %zu, %zu)", path,
                           isfinite(x) ? "out-of-range (for float32)" : "non-finite (after scl_slope/inter)", x, ijk[0],
                           ijk[1], ijk[2]);
        }
        o[i] = (float)x;
    }
    return SD_OK;
}

/* ---- reading ---------------------------------------------------------- */

/* Read up to cap bytes from the start of the file (decompressing if gz). */
static sd_status read_head(const char *path, int gz, unsigned char *buf, size_t cap, size_t *got, sd_error *err)
{
    *got = 0;
    if (gz) {
        gzFile g = gzopen(path, "rb");
        if (!g)
            return sd_fail(err, SD_EFAIL, "%s: cannot open: %s", path, strerror(errno));
        int n = gzread(g, buf, (unsigned)cap);
        int zerr = Z_OK;
        const char *msg = gzerror(g, &zerr);
        if (n < 0 || (zerr != Z_OK && zerr != Z_STREAM_END)) {
            char m[256];
            size_t pl = strlen(path);
            if (msg && strncmp(msg, path, pl) == 0 && strncmp(msg + pl, ": ", 2) == 0)
                msg += pl + 2;      /* zlib prefixes the file name */
            snprintf(m, sizeof m, "%s", msg ? msg : "unknown error");
            gzclose(g);
            return sd_fail(err, SD_EDATA, "%s: corrupt or truncated gzip data (%s)", path, m);
        }
        gzclose(g);
        *got = (size_t)n;
        return SD_OK;
    }
    FILE *f = fopen(path, "rb");
    if (!f)
        return sd_fail(err, SD_EFAIL, "%s: cannot open: %s", path, strerror(errno));
    size_t n = fread(buf, 1, cap, f);
    int bad = ferror(f);
    fclose(f);
    if (bad)
        return sd_fail(err, SD_EFAIL, "%s: read error", path);
    *got = n;
    return SD_OK;
}

/* Read nbytes of image data at offset (of the decompressed stream if gz).
 * The data are read here rather than by libnifti's nifti_image_load, which
 * silently replaces NaN and infinity in float data by 0: a non-finite voxel
 * must be an error (convert_data). */
static sd_status read_data(const char *path, int gz, int64_t offset, void *buf, size_t nbytes, sd_error *err)
{
    unsigned char *p = buf;
    size_t done = 0;
    if (gz) {
        gzFile g = gzopen(path, "rb");
        if (!g)
            return sd_fail(err, SD_EFAIL, "%s: cannot open: %s", path, strerror(errno));
        int ok = gzseek(g, (z_off_t)offset, SEEK_SET) == (z_off_t)offset;
        while (ok && done < nbytes) {
            size_t want = nbytes - done > (1u << 30) ? (1u << 30) : nbytes - done;
            int n = gzread(g, p + done, (unsigned)want);
            if (n <= 0)
                break;
            done += (size_t)n;
        }
        /* read on to the end so that zlib checks the stream's CRC and length */
        int tail_ok = 1;
        if (done == nbytes) {
            unsigned char rest[4096];
            int n;
            while ((n = gzread(g, rest, sizeof rest)) > 0)
                ;
            int zerr = Z_OK;
            gzerror(g, &zerr);
            tail_ok = n == 0 && (zerr == Z_OK || zerr == Z_STREAM_END);
        }
        gzclose(g);
        if (done < nbytes || !tail_ok)
            return sd_fail(err, SD_EDATA, "%s: truncated or corrupt compressed image data (%lld bytes expected)", path,
                           (long long)nbytes);
        return SD_OK;
    }
    FILE *f = fopen(path, "rb");
    if (!f)
        return sd_fail(err, SD_EFAIL, "%s: cannot open: %s", path, strerror(errno));
    if (fseeko(f, (off_t)offset, SEEK_SET) == 0)
        done = fread(p, 1, nbytes, f);
    int bad = ferror(f);
    fclose(f);
    if (bad)
        return sd_fail(err, SD_EFAIL, "%s: read error", path);
    if (done < nbytes)
        return sd_fail(err, SD_EDATA, "%s: truncated image data (%lld bytes expected)", path, (long long)nbytes);
    return SD_OK;
}

/* Byte-swap n values of `size` bytes in place. */
static void swap_data(void *data, size_t n, size_t size)
{
    unsigned char *p = data;
    if (size < 2)
        return;
    for (size_t i = 0; i < n; i++, p += size)
        for (size_t a = 0, b = size - 1; a < b; a++, b--) {
            unsigned char t = p[a];
            p[a] = p[b];
            p[b] = t;
        }
}

sd_status volume_read(const char *path, volume *v, sd_error *err)
{
    memset(v, 0, sizeof *v);
    int gz;
    if (ends_with(path, ".nii.gz"))
        gz = 1;
    else if (ends_with(path, ".nii"))
        gz = 0;
    else
        return sd_fail(err, SD_EDATA, "%s: unsupported file name (expected .nii or .nii.gz)", path);

    struct stat st;
    if (stat(path, &st) != 0) {
        int e = errno;
        return sd_fail(err, (e == ENOENT || e == ENOTDIR) ? SD_EDATA : SD_EFAIL, "%s: cannot open: %s", path,
                       strerror(e));
    }
    if (!S_ISREG(st.st_mode))
        return sd_fail(err, SD_EDATA, "%s: not a regular file", path);
    if (st.st_size == 0)
        return sd_fail(err, SD_EDATA, "%s: empty file", path);

    unsigned char head[NIFTI2_HDR_SIZE];
    size_t got;
    sd_status s = read_head(path, 0, head, 2, &got, err);
    if (s)
        return s;
    int is_gzip = got >= 2 && head[0] == 0x1f && head[1] == 0x8b;
    if (gz && !is_gzip)
        return sd_fail(err, SD_EDATA, "%s: named .gz but not gzip-compressed", path);
    if (!gz && is_gzip)
        return sd_fail(err, SD_EDATA, "%s: gzip-compressed but not named .gz", path);

    s = read_head(path, gz, head, sizeof head, &got, err);
    if (s)
        return s;
    nii_header h;
    nii_layout lay;
    s = decode_header(head, got, path, &h, err);
    if (s)
        return s;
    s = validate_header(&h, path, &lay, err);
    if (s)
        return s;

    int64_t need = lay.offset + lay.nvox * (int64_t)lay.nbyper;
    if (!gz && (int64_t)st.st_size < need)
        return sd_fail(err, SD_EDATA, "%s: truncated: header needs %lld bytes (data at offset %lld), file has %lld",
                       path, (long long)need, (long long)lay.offset, (long long)st.st_size);

    nifti_set_debug_level(0);
    nifti_image *nim = nifti_image_read(path, 0);
    if (!nim)
        return sd_fail(err, SD_EDATA, "%s: libnifti cannot read the header", path);
    if (nim->nx != (int64_t)lay.dim[0] || nim->ny != (int64_t)lay.dim[1] || nim->nz != (int64_t)lay.dim[2] ||
        nim->nvox != lay.nvox || nim->datatype != h.datatype || nim->nbyper != lay.nbyper ||
        nim->iname_offset != lay.offset) {
        nifti_image_free(nim);
        return sd_fail(err, SD_EDATA, "%s: inconsistent header (libnifti reads it differently)", path);
    }
    nifti_image_free(nim);
    size_t nbytes = (size_t)lay.nvox * (size_t)lay.nbyper;
    void *raw = malloc(nbytes ? nbytes : 1);
    if (!raw)
        return sd_fail(err, SD_EFAIL, "%s: out of memory", path);
    s = read_data(path, gz, lay.offset, raw, nbytes, err);
    if (s) {
        free(raw);
        return s;
    }
    if (h.swapped)
        swap_data(raw, (size_t)lay.nvox, (size_t)lay.nbyper);
    s = volume_create(v, lay.dim, lay.type, lay.affine, err);
    if (s) {
        free(raw);
        if (s != SD_EFAIL)
            return s;
        return sd_fail(err, SD_EFAIL, "%s: out of memory", path);
    }
    s = convert_data(&h, &lay, raw, path, v, err);
    free(raw);
    if (s)
        volume_free(v);
    return s;
}

/* ---- writing ---------------------------------------------------------- */

sd_status volume_write(const char *path, const volume *v, sd_error *err)
{
    if (!ends_with(path, ".nii") && !ends_with(path, ".nii.gz"))
        return sd_fail(err, SD_EUSAGE, "%s: output name must end in .nii or .nii.gz", path);
    if (!v->data || (v->type != VOLUME_LABEL && v->type != VOLUME_FLOAT))
        return sd_fail(err, SD_EFAIL, "%s: no volume to write", path);
    for (int a = 0; a < 3; a++)
        if (v->dim[a] == 0 || v->dim[a] > 32767)
            return sd_fail(err, SD_EDATA, "%s: dimension %zu x %zu x %zu does not fit NIfTI-1 (1..32767)", path,
                           v->dim[0], v->dim[1], v->dim[2]);
    if (!all_finite(v->affine, 16))
        return sd_fail(err, SD_EDATA, "%s: non-finite affine", path);
    size_t n = volume_count(v);

    int dt;
    void *buf = NULL;
    const void *src = v->data;
    if (v->type == VOLUME_LABEL) {
        const uint16_t *d = v->data;
        uint16_t mx = 0;
        for (size_t i = 0; i < n; i++)
            if (d[i] > mx)
                mx = d[i];
        if (mx <= 255) {
            dt = DT_UINT8;
            uint8_t *b = malloc(n);
            if (!b)
                return sd_fail(err, SD_EFAIL, "%s: out of memory", path);
            for (size_t i = 0; i < n; i++)
                b[i] = (uint8_t)d[i];
            buf = b;
            src = b;
        } else {
            dt = DT_UINT16;
        }
    } else {
        dt = DT_FLOAT32;
    }

    char tmp[4096];
    sd_status s = atomic_tmpname(path, tmp, sizeof tmp, err);
    if (s) {
        free(buf);
        return s;
    }
    nifti_set_debug_level(0);
    int64_t dims[8] = {3, (int64_t)v->dim[0], (int64_t)v->dim[1], (int64_t)v->dim[2], 1, 1, 1, 1};
    nifti_image *nim = nifti_make_new_nim(dims, dt, 0);
    if (!nim) {
        free(buf);
        return sd_fail(err, SD_EFAIL, "%s: cannot create NIfTI image", path);
    }
    nim->nifti_type = NIFTI_FTYPE_NIFTI1_1;
    double vox[3];
    for (int c = 0; c < 3; c++)
        vox[c] = sqrt(v->affine[c] * v->affine[c] + v->affine[4 + c] * v->affine[4 + c] +
                      v->affine[8 + c] * v->affine[8 + c]);
    nim->dx = nim->pixdim[1] = vox[0];
    nim->dy = nim->pixdim[2] = vox[1];
    nim->dz = nim->pixdim[3] = vox[2];
    nim->xyz_units = NIFTI_UNITS_MM;
    nim->time_units = NIFTI_UNITS_UNKNOWN;
    nim->scl_slope = 1.0;
    nim->scl_inter = 0.0;
    nifti_dmat44 m;
    for (int r = 0; r < 4; r++)
        for (int c = 0; c < 4; c++)
            m.m[r][c] = v->affine[4 * r + c];
    nim->sform_code = NIFTI_XFORM_ALIGNED_ANAT;
    nim->sto_xyz = m;
    nim->sto_ijk = nifti_dmat44_inverse(m);
    nim->qform_code = NIFTI_XFORM_ALIGNED_ANAT;
    double qdx, qdy, qdz;
    nifti_dmat44_to_quatern(m, &nim->quatern_b, &nim->quatern_c, &nim->quatern_d, &nim->qoffset_x,
                            &nim->qoffset_y, &nim->qoffset_z, &qdx, &qdy, &qdz, &nim->qfac);
    nim->pixdim[0] = nim->qfac;
    nim->qto_xyz = nifti_quatern_to_dmat44(nim->quatern_b, nim->quatern_c, nim->quatern_d, nim->qoffset_x,
                                           nim->qoffset_y, nim->qoffset_z, vox[0], vox[1], vox[2], nim->qfac);
    nim->qto_ijk = nifti_dmat44_inverse(nim->qto_xyz);

    if (nifti_set_filenames(nim, tmp, 0, 1) != 0 || !nim->fname || strcmp(nim->fname, tmp) != 0 || !nim->iname ||
        strcmp(nim->iname, tmp) != 0) {
        nifti_image_free(nim);
        free(buf);
        return sd_fail(err, SD_EFAIL, "%s: libnifti does not accept the name %s", path, tmp);
    }
    nim->data = (void *)src;
    znzFile fp = nifti_image_write_hdr_img(nim, 3, "wb");   /* 1 = with data, 2 = leave open */
    int ok = !znz_isnull(fp);
    if (ok && znzclose(fp) != 0)
        ok = 0;
    nim->data = NULL;
    nifti_image_free(nim);
    free(buf);
    if (!ok) {
        atomic_discard(tmp);
        return sd_fail(err, SD_EFAIL, "%s: write failed", path);
    }
    return atomic_commit(tmp, path, err);
}
