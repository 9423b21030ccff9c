/* Bone frames on the reference surfaces (SPEC §4; thesis §3.2.1,
 * eq. 3.22-3.32): the anatomical helpers d = unit(c_MC1 - c_TZ),
 * u = unit(c_MC2 - c_MC1), p = unit(d x u) (c: surface centroids); the
 * PCA frames of MC1, MC2, MC3 (pca_frame.h; x.x_TZ > 0 for MC1, x.p > 0
 * for MC2, MC3); the TZ frame (SPEC §4 step 4) from the paraboloid frame
 * of its automatically selected articular patch (articular.h,
 * paraboloid.h): y = z_P, x = x_P, z = x x y, x and z flipped together
 * if x.p < 0, origin the centre of the convex circle, either the circle
 * fitted to the convex profile (FRAME_RADIUS_CIRCLE, default: unbiased
 * for a circular arc) or the thesis's vertex - r z_P with r = 1/(2|p_a|)
 * (eq. 3.32). Optionally (complete) the paraboloid is fitted once more on
 * V_S completed mirror-symmetric along the concave direction
 * (patch_mirror.h), the convex circle still on V_S. All in the reference
 * image's millimetres; every frame right-handed. */
#ifndef SADDLE_FRAME_H
#define SADDLE_FRAME_H

#include <jansson.h>
#include "articular.h"
#include "error.h"
#include "geom.h"
#include "mesh.h"
#include "paraboloid.h"
#include "pca_frame.h"

typedef enum { FRAME_RADIUS_PARABOLOID = 0, FRAME_RADIUS_CIRCLE = 1 } frame_radius;

typedef struct {
    artic_params select;        /* V_S (SPEC §4 TZ step 1) */
    parab_params parab;         /* the paraboloid search */
    frame_radius radius;        /* r of the fitted convex circle (default) or eq. 3.32 */
    pca_weighting pca;          /* surface integral (default) or vertices (eq. 3.22 literally) */
    double ambiguity;           /* relative eigenvalue gap flagged as ambiguous [0.05] */
    size_t min_vertices;        /* fewer articular vertices are flagged [100] */
    int restart_check;          /* rerun the TZ search from a perturbed start and compare [1] */
    int complete;               /* fit the paraboloid again on V_S completed mirror-symmetric along the
                                   concave direction (patch_mirror.h) [0] */
    double complete_bin;        /* its cell size, mm [0.5] */
    double complete_tol;        /* its distance from the fitted surface, mm [0.5] */
} frame_params;

typedef struct {
    vec3 origin, x, y, z;
} bone_frame;

#define FRAME_MAX_WARN 8

typedef struct {
    bone_frame f;               /* the TZ frame (SPEC §4 step 4) */
    artic_patch patch;          /* V_S */
    artic_patch completed;      /* V_S completed (patch_mirror.h) if asked for, else n = 0 */
    parab_fit fit;              /* the paraboloid frame (origin, x_P convex, y_P, z_P out), fitted on V_S or on
                                   the completed patch */
    double r;                   /* radius used for the origin */
    frame_radius radius_used;   /* how (circle unless there is no convex direction) */
    double r_paraboloid;        /* 1/(2|p_a|), eq. 3.32 */
    double r_circle;            /* radius of the fitted convex circle (NAN if none) */
    vec3 circle_centre;
    int saddle;
    char saddle_why[256];
    double restart_move_mm, restart_turn_rad;   /* NAN if not run */
    int ambiguous;
    int nwarn;
    char warn[FRAME_MAX_WARN][320];
} tz_frame;

typedef struct {
    vec3 centroid[4];           /* centroids of TZ, MC1, MC2, MC3 (same weighting as the PCA) */
    vec3 d, u, p;               /* distal, ulnar, palmar (SPEC §4) */
    tz_frame tz;
    pca_frame mc[3];            /* MC1, MC2, MC3 */
    int failed_bone;            /* on failure: 0 TZ, 1 MC1, 2 MC2, 3 MC3, -1 none or all */
} frame_result;

void frame_defaults(frame_params *p);

/* Frames of the four reference surfaces (closed, outward normals). Library
 * messages name no file; on failure out->failed_bone says which input the
 * message is about, so the caller can name its file. */
sd_status frame_compute(const mesh *tz, const mesh *mc1, const mesh *mc2, const mesh *mc3, const frame_params *p,
                        frame_result *out, sd_error *err);

void frame_result_free(frame_result *r);

/* frame -> reference mm: columns x, y, z, origin (row-major 4x4). */
xform bone_frame_matrix(const bone_frame *f);

/* The output document: per bone origin, axes (rows x, y, z), matrix,
 * euler_deg (R = Rx Ry Rz), det, and the TZ fit, selection, convergence
 * and warnings. */
json_t *frame_result_json(const frame_result *r, const frame_params *p);

#endif
