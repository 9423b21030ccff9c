/* libFuzzer target: NIfTI-1 / NIfTI-2 header validation
 * (volume_parse_header) and, for inputs whose header passes and whose data
 * are small, the whole reader (volume_read) on the same bytes written to a
 * temporary .nii file. An input that starts with the gzip magic is also
 * tried as a .nii.gz file when its decompressed header is valid and small,
 * so the compressed data path is fuzzed too. */
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <unistd.h>
#include <zlib.h>

#include "volume.h"

/* Do not let a header claim more than this many voxels on the data path
 * (the reader would legitimately allocate them). */
#define FUZZ_MAX_VOXELS ((size_t)1 << 20)

static int small_enough(const size_t d[3])
{
    return d[0] * d[1] * d[2] <= FUZZ_MAX_VOXELS;
}

static void read_as_file(const uint8_t *data, size_t size, const char *ext)
{
    char path[64];
    snprintf(path, sizeof path, "/tmp/fuzz_nifti-%ld%s", (long)getpid(), ext);
    FILE *f = fopen(path, "wb");
    if (!f)
        return;
    int ok = fwrite(data, 1, size, f) == size;
    if (fclose(f) != 0)
        ok = 0;
    if (ok) {
        volume v;
        sd_error err;
        if (volume_read(path, &v, &err) == SD_OK) {
            size_t counts[5];
            volume_label_counts(&v, counts, 4);
            volume_free(&v);
        }
    }
    remove(path);
}

/* Decompress at most cap bytes of a gzip stream held in memory. */
static size_t gunzip_head(const uint8_t *data, size_t size, uint8_t *out, size_t cap)
{
    z_stream zs;
    memset(&zs, 0, sizeof zs);
    if (inflateInit2(&zs, 16 + MAX_WBITS) != Z_OK)
        return 0;
    zs.next_in = (Bytef *)data;
    zs.avail_in = (uInt)size;
    zs.next_out = out;
    zs.avail_out = (uInt)cap;
    int r;
    do {
        r = inflate(&zs, Z_NO_FLUSH);
    } while (r == Z_OK && zs.avail_out > 0 && zs.avail_in > 0);
    size_t n = cap - zs.avail_out;
    inflateEnd(&zs);
    return n;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    size_t dim[3];
    double affine[16];
    sd_error err;
    if (volume_parse_header(data, size, "fuzz.nii", dim, affine, &err) == SD_OK) {
        if (small_enough(dim))
            read_as_file(data, size, ".nii");
        return 0;
    }
    if (size >= 18 && size <= (1u << 20) && data[0] == 0x1f && data[1] == 0x8b) {
        uint8_t head[540];
        size_t n = gunzip_head(data, size, head, sizeof head);
        if (volume_parse_header(head, n, "fuzz.nii.gz", dim, affine, &err) == SD_OK && small_enough(dim))
            read_as_file(data, size, ".nii.gz");
    }
    return 0;
}
