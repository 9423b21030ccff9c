/* The phantom subject of SPEC §10: the analytic bones of phantom_shapes.h
 * placed in scanner space, voxelised with supersampling into a reference
 * and a detail label volume, optionally perturbed (boundary noise, holes,
 * stray islands) and mirrored (a left hand), plus truth.json with every
 * rigid motion, the true frames and poses and the analytic volumes.
 *
 * Conventions (all matrices 4x4 row-major, rigid unless said otherwise):
 *  - phantom coordinates = the true TZ frame (x palmar, y distal, z ulnar);
 *  - reference_placement: phantom -> reference-image mm (a seeded random
 *    rotation of 20-60 degrees about a random axis and a translation of up
 *    to 40 mm per axis); detail_placement: phantom -> detail-image mm, drawn
 *    the same way from another stream;
 *  - MC1 body coordinates = phantom coordinates of the unposed MC1;
 *    mc1_reference_posture and mc1_detail_posture map them into phantom
 *    coordinates;
 *  - image grids are oblique by default: index axes = the columns of a
 *    seeded random rotation of 5-20 degrees (an oblique acquisition), so the
 *    sform is R diag(voxel) plus an offset; --axis-aligned makes R = I.
 *    The affine is rounded to float32 before voxelising, so the file's
 *    sform is exactly the geometry that was voxelised.
 *  - a left hand (--mirror) is the exact mirror image x -> -x in scanner
 *    space of the right-hand images (volume_mirror applied to both); the
 *    truth stays in the right-hand space that ingest produces for side
 *    "left", and scanner_from_right (diag(-1, 1, 1, 1)) maps it to the
 *    files' scanner space. */
#ifndef SADDLE_PHANTOM_H
#define SADDLE_PHANTOM_H

#include <jansson.h>
#include <stdint.h>

#include "error.h"
#include "volume.h"

typedef struct {
    uint64_t seed;          /* [1] */
    double noise;           /* fraction of boundary voxels flipped, [0] in [0, 1] */
    long islands;           /* stray blobs per image [0] */
    long holes;             /* interior holes per image [0] */
    int mirror;             /* left hand [0] */
    int axis_aligned;       /* grid axes = scanner axes [0: oblique] */
    int supersample;        /* sub-samples per voxel edge near the surface [4] */
} phantom_options;

void phantom_options_default(phantom_options *o);
/* SD_EUSAGE with a message if an option is out of range. */
sd_status phantom_options_check(const phantom_options *o, sd_error *err);
json_t *phantom_options_json(const phantom_options *o);

typedef struct {
    volume reference;       /* labels TZ=1, MC1=2, MC2=3, MC3=4 */
    volume detail;          /* labels TZ=1, MC1=2 */
    json_t *truth;
} phantom_output;

/* Build both images and the truth in memory. */
sd_status phantom_build(const phantom_options *o, phantom_output *out, sd_error *err);
void phantom_output_free(phantom_output *out);

/* Write OUTDIR/reference.nii.gz, OUTDIR/detail.nii.gz and OUTDIR/truth.json
 * (created if missing): all three go to temporary names first and are
 * renamed at the end, truth.json last, so a failure leaves none of them. */
sd_status phantom_write(const phantom_output *out, const char *outdir, sd_error *err);

/* Summary figures for the stage's --report (volumes, sizes). */
json_t *phantom_summary_json(const phantom_output *out);

#endif
