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
    double neighbours_mean;         /* mean size of the D-tilde neighbourhood (v_i counted if in it) */
} correct_report;

/* Neighbourhood of D-tilde (eq. 3.20).
 * - rings = K >= 1: the plain mean over the vertices within K edges of v_i
 *   (v_i excluded); K = 1 is SPEC §3 step 5 / eq. 3.20 (the 1-ring),
 *   `saddle-correct --rings 1`.
 * - rings = 0 (CORRECT_RINGS_AUTO, the default): a Gaussian mean filter of
 *   D-bar on the surface, D-tilde_i = sum_j w_j D-bar_j / sum_j w_j with
 *   w_j = exp(-|v_j - v_i|^2 / (2 sigma^2)) over v_i itself and every
 *   vertex reachable from v_i along mesh edges through vertices within
 *   3 sigma of v_i (walking along edges keeps the filter on one sheet
 *   where the bone is thinner than that); sigma = the largest voxel edge of
 *   the label volume (correct_defaults).
 * Why the default is a Gaussian sized by the voxel: the boundary points are
 * the voxel faces, so D-bar carries the staircase's quantisation error,
 * whose amplitude and period are the voxel edge of the coarsest axis, and
 * D-tilde is the filter meant to cancel it (thesis: "similar to mean
 * filtering"). A 1-ring reaches about one edge of the marching-cubes mesh,
 * i.e. about one voxel of the grid's own spacing, so on an anisotropic grid
 * it averages the coarse axis's steps over too few fine voxels and the
 * corrected surface follows the staircase. A Gaussian of one coarse voxel
 * averages it out in every direction on the surface while weighting the
 * vertex's own surroundings most, so that real changes of the offset (at
 * edges and corners of a bone) are blurred less than by a uniform ball.
 * Measured (mean |error|, mm):
 *   voxelised spheres (r = 6, 10, 15 mm, seven placements on the grid; box
 *   7, marching cubes, correction), radial error, worst placement:
 *   0.52 mm isotropic 1-ring 0.044, default 0.028; 0.99 x 0.52 x 0.52 mm
 *   1-ring 0.071, default 0.035; 0.34 x 0.38 x 0.34 mm 0.029, 0.018;
 *   phantom detail TZ and MC1 (seeds 1, 2; box 3), against the same bone
 *   from the 0.34 mm reference image: uncorrected 0.069-0.085, 1-ring
 *   0.081-0.089 (worse than none: it follows the staircase), default
 *   0.060-0.072; E (eq. 3.12, against the voxel faces themselves) falls by
 *   7-9 % with the default and by 16-28 % with the 1-ring, which fits the
 *   staircase (thesis Table 3.2 likewise has the filtered correction at a
 *   larger E than the unfiltered one). A uniform mean over a 1.5-voxel ball
 *   met the sphere target too (0.040) but raised E by up to 3 % on the
 *   phantom, hence the Gaussian weights and v_i's part in the mean. */
typedef struct {
    int rings;              /* 0: Gaussian of `sigma`; K >= 1: K-ring mean */
    double sigma;           /* mm, for rings = 0 */
} correct_params;

#define CORRECT_RINGS_AUTO 0
#define CORRECT_SIGMA_VOXELS 1.0    /* sigma in largest voxel edges */
#define CORRECT_TRUNCATE 3.0        /* neighbourhood radius in sigmas */

/* rings = 0, sigma = CORRECT_SIGMA_VOXELS x the largest voxel edge of
 * `labels` (the column norms of its affine). */
void correct_defaults(correct_params *p, const volume *labels);

/* The correction: D-bar_i = mean of D over the points whose nearest vertex
 * is v_i; D-tilde_i = (weighted) mean of D-bar_j over the neighbourhood of
 * v_i (see correct_params) among the vertices that have a D-bar, 0 if none
 * (eq. 3.20);
 * v_i <- v_i - D-tilde_i n_i, all at once; normals are then recomputed and
 * the accuracy measured again. Normals are computed here if missing.
 * rep may be NULL. */
sd_status correct_mesh(mesh *m, const double *pts, size_t npts, const correct_params *p, correct_report *rep,
                       sd_error *err);

#endif
