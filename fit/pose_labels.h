/* Refinement of a detail -> reference pose against the detail image's own
 * labels (the last step of saddle-pose when the label volume is given).
 *
 * Why: ICP matches the detail *surface*, and a surface made from 0.99 x
 * 0.52 x 0.52 mm voxels carries errors of a tenth of a voxel that depend on
 * where the grid falls on the bone (smoothing, marching cubes and the
 * accuracy correction all work in voxel steps). On a bone the detail image
 * cuts (MC1: its base and a short length of the shaft, nearly round in section) the
 * twist about the long axis has a lever of about 1 mm RMS, so such errors
 * turn the ICP optimum by up to 1.3 deg (phantom, test_pose.py).
 *
 * The labels themselves carry the information without those errors: a
 * voxel is labelled bone when its centre lies inside the bone (what a
 * majority or 50 % partial-volume rule gives, to first order in the
 * voxel's size over the surface's radius). So the pose should put the
 * centres of the bone's boundary voxels (those with a 6-neighbour of the
 * other kind) inside the reference surface and the others outside it. With
 * s_v the signed distance of centre v moved by the pose from the reference
 * surface (point-to-plane at its nearest reference vertex; positive
 * outside) and y_v = -1 for a bone voxel, +1 for the others, the pose
 * minimises the logistic loss
 *     sum_v  tau * log(1 + exp(-y_v s_v / tau)),
 * a smooth count of the voxels on the wrong side, by Newton steps (rotation
 * about the centroid of the voxels used), with tau lowered in stages from
 * 0.6 to 0.01875 of the smallest voxel edge (about 0.01 mm on the detail
 * grid, the scale of the reference surface's own error: on the phantom MC1
 * 0.075 left 0.1 deg more scatter). A voxel on the wrong side by more than
 * `cut` (0.2 voxel, over three SD of the reference surface's error) is a
 * segmentation outlier (noise, a stray voxel) and left out of that step:
 * with it a few hundred flipped boundary voxels pull the pose by 0.5 deg,
 * without it by less than 0.1 deg (0.3 voxel let some pull: phantom seed 5
 * with noise 0.28 deg, against 0.16).
 *
 * Voxels within `border` voxels of the image's edge (where the field of view
 * cuts the bone, their neighbours are unknown) and centres farther than
 * `reach` from the reference surface are not used. */
#ifndef SADDLE_POSE_LABELS_H
#define SADDLE_POSE_LABELS_H

#include <stddef.h>
#include "error.h"
#include "geom.h"
#include "icp.h"
#include "volume.h"

typedef struct {
    double tau_start;       /* logistic scale of the first stage, in smallest voxel edges [0.6] */
    double tau_end;         /* ... of the last stage (each stage halves it) [0.01875] */
    double cut;             /* wrong side by more than this (voxel edges): an outlier [0.2] */
    double reach;           /* mm: centres farther from the reference surface are not used [2] */
    int border;             /* voxels this near the image's edge are not used [2] */
    int max_steps;          /* Newton steps per stage [40] */
} label_fit_params;

void label_fit_defaults(label_fit_params *p);

typedef struct {
    xform pose;             /* the refined detail -> reference pose */
    size_t boundary_voxels; /* boundary voxels of the label away from the image's edge */
    size_t used;            /* of those, within reach of the reference surface at the end */
    size_t wrong_side;      /* used voxels on the wrong side at the end */
    size_t outliers;        /* ... by more than the cut (left out) */
    double tau_mm, cut_mm;  /* the last stage's scale and the cut */
    double moved_deg;       /* rotation from the start pose */
    double moved_mm;        /* move of the used voxels' centroid from the start pose */
    int steps;              /* Newton steps in all */
    int converged;          /* the last stage's step fell below 1e-9 (mm and rad x the lever) */
} label_fit_result;

/* Refine `start` (detail mm -> reference mm). labels: the detail label
 * volume in the detail surface's millimetres; label: the bone's value.
 * SD_EDATA if the label has fewer than 100 usable boundary voxels or the
 * Newton system is singular. */
sd_status label_fit_refine(const volume *labels, int label, const icp_target *ref, xform start,
                           const label_fit_params *p, label_fit_result *out, sd_error *err);

#endif
