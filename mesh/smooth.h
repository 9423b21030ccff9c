/* Voxel smoothing of one label (SPEC §3 steps 1-2, thesis eq. 3.6-3.8).
 *
 * B = (label == L) as float, filtered in voxel index space with zero
 * outside the volume (scipy.ndimage's mode='constant', cval=0):
 *   box      n x n x n, n odd, M = 1/n^3 (eq. 3.7); separable running sums,
 *            exact integer counts, O(1) per voxel whatever n;
 *   gaussian sigma in voxels, separable, the 1-D kernel exp(-d^2/(2 sigma^2))
 *            normalised to sum 1 (not eq. 3.8's 1/(2 pi sigma)^3, SPEC §9),
 *            truncated at |d| <= int(truncate * sigma + 0.5) as scipy does.
 * Only the label's bounding box grown by the kernel radius is computed;
 * everything else is exactly zero. A label voxel on the volume border
 * would leave the isosurface open: the output is then padded by one empty
 * voxel on every side (SPEC §2; the affine keeps mm positions), and
 * info->padded says so. */
#ifndef SADDLE_SMOOTH_H
#define SADDLE_SMOOTH_H

#include <stddef.h>

#include "error.h"
#include "volume.h"

#define SMOOTH_BOX_MAX 39       /* n^3 counts fit in 16 bits */

typedef enum { SMOOTH_BOX = 0, SMOOTH_GAUSSIAN = 1 } smooth_kind;

typedef struct {
    smooth_kind kind;
    int box;                    /* n, odd, 1..SMOOTH_BOX_MAX */
    double sigma;               /* voxels, > 0 */
    double truncate;            /* kernel radius in sigmas (scipy: 4) */
} smooth_params;

/* box 7 (the thesis's reference images), sigma 1, truncate 4. */
void smooth_params_default(smooth_params *p);

typedef struct {
    size_t voxels;              /* voxels with the label */
    size_t label_lo[3], label_hi[3];    /* their bounding box, inclusive, input indices */
    size_t lo[3], hi[3];        /* region computed, half-open, output indices */
    int radius;                 /* kernel radius in voxels */
    int padded;                 /* output padded by one voxel (label on the border) */
} smooth_info;

/* Smooth (labels == label) into out, a new FLOAT volume with the grid of
 * labels (padded by one voxel if the label touches the border). labels
 * must be a LABEL volume. Errors: SD_EUSAGE for bad parameters, SD_EDATA
 * for a non-label volume or an empty label ("<name>: no voxels with label
 * L"), SD_EFAIL for memory. info may be NULL. */
sd_status smooth_label(const volume *labels, int label, const smooth_params *p, const char *name, volume *out,
                       smooth_info *info, sd_error *err);

#endif
