/* Scan the raw data of a float NIfTI file for NaN / infinity; see
 * nifti_finite.h. */
#include "nifti_finite.h"

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <nifti2_io.h>

static void swap_bytes(unsigned char *p, size_t n, size_t size)
{
    for (size_t i = 0; i < n; i++, p += size)
        for (size_t a = 0, b = size - 1; a < b; a++, b--) {
            unsigned char t = p[a];
            p[a] = p[b];
            p[b] = t;
        }
}

sd_status nifti_check_finite(const char *path, sd_error *err)
{
    nifti_set_debug_level(0);
    nifti_image *nim = nifti_image_read(path, 0);
    if (!nim)
        return SD_OK;
    size_t size = nim->datatype == DT_FLOAT32 ? 4 : nim->datatype == DT_FLOAT64 ? 8 : 0;
    if (!size || nim->nvox <= 0 || !nim->iname) {
        nifti_image_free(nim);
        return SD_OK;
    }
    int swap = nim->byteorder != nifti_short_order();
    znzFile fp = znzopen(nim->iname, "rb", nifti_is_gzfile(nim->iname));
    if (znz_isnull(fp)) {
        nifti_image_free(nim);
        return SD_OK;
    }
    sd_status st = SD_OK;
    if (znzseek(fp, (znz_off_t)nim->iname_offset, SEEK_SET) < 0) {
        st = sd_fail(err, SD_EFAIL, "%s: cannot seek to the image data", path);
        goto done;
    }
    enum { CHUNK = 1 << 16 };
    unsigned char *buf = malloc(CHUNK * size);
    if (!buf) {
        st = sd_fail(err, SD_EFAIL, "%s: out of memory", path);
        goto done;
    }
    size_t n = (size_t)nim->nvox, done_ = 0;
    while (done_ < n) {
        size_t want = n - done_ < CHUNK ? n - done_ : CHUNK;
        size_t got = znzread(buf, size, want, fp);
        if (got == 0)
            break;              /* truncated: volume_read reports it */
        if (swap)
            swap_bytes(buf, got, size);
        for (size_t i = 0; i < got; i++) {
            double x;
            if (size == 4) {
                float f;
                memcpy(&f, buf + 4 * i, 4);
                x = f;
            } else {
                memcpy(&x, buf + 8 * i, 8);
            }
            if (!isfinite(x)) {
                size_t q = done_ + i, nx = (size_t)nim->nx, ny = (size_t)nim->ny;
                st = sd_fail(err, SD_EDATA, "%s: non-finite value (%s) at voxel (%zu, %zu, %zu)", path,
                             isnan(x) ? "nan" : "inf", q % nx, q / nx % ny, q / (nx * ny));
                break;
            }
        }
        if (st)
            break;
        done_ += got;
    }
    free(buf);
done:
    znzclose(fp);
    nifti_image_free(nim);
    return st;
}
