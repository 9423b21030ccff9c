/* Volumes: a 3-D grid with a voxel -> millimetre affine, read from and
 * written to NIfTI-1 / NIfTI-2 (.nii, .nii.gz) through libnifti.
 * Index order: i fastest, then j, then k (NIfTI order). */
#ifndef SADDLE_VOLUME_H
#define SADDLE_VOLUME_H

#include <stddef.h>
#include <stdint.h>
#include "error.h"

typedef enum {
    VOLUME_LABEL = 1,   /* uint16_t labels */
    VOLUME_FLOAT = 2    /* float intensities / smoothed volumes */
} volume_type;

typedef struct {
    size_t dim[3];          /* nx, ny, nz */
    double affine[16];      /* row-major 4x4: (i, j, k, 1) -> (x, y, z, 1) mm */
    double voxel[3];        /* voxel edge lengths in mm (column norms of affine) */
    volume_type type;
    void *data;             /* uint16_t* or float*, dim[0]*dim[1]*dim[2] */
} volume;

/* Allocate a zero-filled volume with the given affine (NULL: identity). */
sd_status volume_create(volume *v, const size_t dim[3], volume_type type, const double affine[16], sd_error *err);
void volume_free(volume *v);
size_t volume_count(const volume *v);
static inline size_t volume_index(const volume *v, size_t i, size_t j, size_t k)
{
    return i + v->dim[0] * (j + v->dim[1] * k);
}

/* Read a NIfTI-1 or NIfTI-2 file. Integer data (any width) become labels
 * and must be integral and in [0, 65535]; float data keep their values
 * (scl_slope/inter applied). The affine comes from sform if sform_code > 0,
 * else qform if qform_code > 0, else pixdim only (SPEC §2). Every failure is
 * SD_EDATA with "<path>: <what>": missing, truncated, zero or absurd
 * dimensions, unsupported datatype, corrupt gzip, non-finite affine, and a
 * non-finite voxel (NaN or infinity in float data: "<path>: non-finite value
 * (nan) at voxel (i, j, k)", the first in file order). An I/O error other
 * than a missing file is SD_EFAIL. */
sd_status volume_read(const char *path, volume *v, sd_error *err);

/* Validate a NIfTI-1 or NIfTI-2 header held in memory (either byte order):
 * sizeof_hdr, magic (single-file "n+1" / "n+2" only), dimensions,
 * datatype, data offset, pixdim and the affine chosen as volume_read
 * chooses it. The same checks as volume_read; `name` is used in messages.
 * dim_out and affine_out may be NULL. This is what the fuzz target drives. */
sd_status volume_parse_header(const void *data, size_t size, const char *name, size_t dim_out[3],
                              double affine_out[16], sd_error *err);

/* Write NIfTI-1 (.nii or .nii.gz by extension) with sform = qform = the
 * affine (code 2, aligned anatomy), atomically. Labels are written as uint8
 * when they all fit, else uint16; floats as float32. Deterministic bytes. */
sd_status volume_write(const char *path, const volume *v, sd_error *err);

/* Voxel (i, j, k) -> mm and mm -> continuous voxel index. */
void volume_to_mm(const volume *v, double i, double j, double k, double out[3]);
void volume_from_mm(const volume *v, const double p[3], double out[3]);

/* Label extraction: out = (v == label) as a LABEL volume of 0/1. */
sd_status volume_extract_label(const volume *v, int label, volume *out, sd_error *err);

/* Keep the largest 6-connected component of label in v (in place); what was
 * dropped is reported. */
typedef struct {
    size_t components;      /* components found before */
    size_t kept_voxels;
    size_t dropped_voxels;
    size_t dropped_components;
} volume_lcc_report;
sd_status volume_keep_largest(volume *v, int label, volume_lcc_report *rep, sd_error *err);

/* Pad by n empty voxels on every side, adjusting the affine so that mm
 * positions are unchanged. */
sd_status volume_pad(const volume *v, size_t n, volume *out, sd_error *err);

/* Mirror for a left hand: flip the i axis of the data and compose the affine
 * with a reflection x -> -x in scanner space, so that the mm geometry is
 * the mirror image (a right hand) and the stored affine stays right-handed
 * in index order. The reflection is x_mm -> -x_mm. */
sd_status volume_mirror(volume *v, sd_error *err);

/* Count voxels with each label 0..max_label (counts has max_label+1 slots). */
void volume_label_counts(const volume *v, size_t *counts, int max_label);

#endif
