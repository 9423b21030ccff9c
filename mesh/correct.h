/* Accuracy of a bone surface with respect to its label volume and the
 * correction of the offset that voxel smoothing leaves (SPEC §3 step 5,
 * thesis eq. 3.11, 3.12, 3.20).
 *
 * Boundary voxels P: on every grid line along each of the three index axes,
 * the first and the last voxel of the label. Reference point of such a
 * voxel: with CORRECT_REF_FACES (the default) its outer face, i.e. the voxel
 * centre shifted half a voxel outward along the axis of the grid line (the
 * segmented boundary lies there), mapped through the affine to mm; with
 * CORRECT_REF_CENTRES the voxel centre, as the thesis did (which puts a
 * corrected surface about half a voxel inside the segmentation). With faces
 * every (voxel, line, side) is its own point; with centres P is a set of
 * voxels (a voxel that ends several lines counts once).
 *
 * For each p in P: v_p = nearest vertex (Euclidean), n_p its vertex normal
 * (eq. 3.4), D = (v_p - p) . n_p (eq. 3.11), positive where the surface lies
 * outside the segmented boundary. E = mean |D| (eq. 3.12 reports a sum; SPEC
 * §9: Table 3.2 reports mean and SD, as here). */
#ifndef SADDLE_CORRECT_H
#define SADDLE_CORRECT_H

#include <stddef.h>
#include <stdint.h>
#include "error.h"
#include "mesh.h"
#include "volume.h"

typedef enum { CORRECT_REF_FACES = 0, CORRECT_REF_CENTRES = 1 } correct_reference;

/* Reference points of the boundary voxels of `label` in the label volume
 * (3*n doubles, mm, malloc'd; the caller frees *pts). A label that is
 * absent is SD_EDATA. `name` (file name) is used in messages. */
sd_status correct_boundary_points(const volume *labels, int label, correct_reference ref, const char *name,
                                  double **pts, size_t *n, sd_error *err);

/* Summary of D over P. SD is the sample standard deviation (n - 1). */
typedef struct {
    size_t points;          /* |P| */
    double mean_abs;        /* E: mean |D|, mm */
    double sd_abs;          /* SD of |D| */
    double signed_mean;     /* mean D (> 0: surface outside the boundary) */
    double sd_signed;       /* SD of D */
    double max_abs;         /* max |D| */
} correct_accuracy;

/* D for every point of P against the mesh (which must carry vertex normals,
 * mesh_compute_normals). D (npts) and nearest (npts vertex indices) are
 * optional outputs (NULL to skip). */
sd_status correct_accuracy_eval(const mesh *m, const double *pts, size_t npts, correct_accuracy *acc,
                                double *D, uint32_t *nearest, sd_error *err);

typedef struct {
    correct_accuracy before, after;
    size_t vertices_with_points;    /* vertices that are the nearest of some p (have a D-bar) */
    size_t vertices_moved;          /* vertices with a nonzero D-tilde */
    double shift_mean;              /* mean |D-tilde| over all vertices, mm */
    double shift_max;               /* max |D-tilde| */
} correct_report;

/* The correction: D-bar_i = mean of D over the points whose nearest vertex
 * is v_i; D-tilde_i = mean of D-bar_j over the neighbours j of v_i that
 * have a D-bar, 0 if none (eq. 3.20); v_i <- v_i - D-tilde_i n_i, all at
 * once; normals are then recomputed and the accuracy measured again.
 * rings = 1 is SPEC §3 step 5 / eq. 3.20: the neighbours are the 1-ring.
 * rings = K > 1 averages over all vertices within K edges of v_i (v_i
 * itself excluded): a wider mean filter of D-bar for coarse voxels, whose
 * staircase terraces are wider than a 1-ring. Normals are computed here if
 * missing. rep may be NULL. */
sd_status correct_mesh(mesh *m, const double *pts, size_t npts, int rings, correct_report *rep, sd_error *err);

#endif
