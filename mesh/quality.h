/* Surface quality report (SPEC §3 step 9, thesis Tables 3.2 and 3.3).
 *
 * - triangle area (eq. 3.10): mean and SD over faces;
 * - edge ratio: longest / shortest edge of each face (>= 1; SPEC §9: the
 *   thesis's eq. 3.9 is inverted w.r.t. its Table 3.3); faces with a
 *   zero-length edge are left out and counted;
 * - mean curvature H (thesis eq. 3.13-3.18), reported as the mean and SD
 *   of |H| (H = (k1 + k2) / 2; a sphere of radius r has |H| = 1/r). Three
 *   estimators (quality_params.curvature):
 *   QUALITY_CURVATURE_SPEC, SPEC §3 step 9 as written: at each vertex a
 *     frame with z = n_i (vertex normal, eq. 3.4), x any unit vector
 *     perpendicular to it, y = z x x (eq. 3.16, 3.17); z = p_a x^2 + p_b xy
 *     + p_c y^2 + p_d fitted by least squares (eq. 3.15) to the vertex (the
 *     origin; it pins p_d, without which a regular ring would leave p_a +
 *     p_c undetermined) and its 1-ring, in coordinates scaled by the mean
 *     ring radius, with a pseudo-inverse (a degenerate ring gives the
 *     minimum-norm solution); H = p_a + p_c (eq. 3.18); mean and SD over
 *     the vertices (the thesis's "mean of |H_i| of all vertices").
 *   QUALITY_CURVATURE_PARABOLOID: the same fit with linear terms p_e x +
 *     p_f y, so the paraboloid may tilt against n_i, and H the mean
 *     curvature of the graph at the origin, ((1 + f_y^2) f_xx - 2 f_x f_y
 *     f_xy + (1 + f_x^2) f_yy) / (2 (1 + f_x^2 + f_y^2)^(3/2)) with f_xx =
 *     2 p_a, f_xy = p_b, f_yy = 2 p_c, f_x = p_e, f_y = p_f (= p_a + p_c when
 *     the gradient vanishes); mean and SD over the vertices.
 *   QUALITY_CURVATURE_EDGE (the default): the mean curvature of the
 *     polyhedral surface itself, which lives on its edges: edge e with
 *     signed dihedral angle theta_e (between its faces' normals, > 0 where
 *     convex) carries the integral theta_e |e| / 2 (Steiner's formula;
 *     Cohen-Steiner & Morvan 2003), shared equally by its two vertices, so
 *     H_i = sum_e theta_e |e| / (4 A_i) with A_i the vertex area (a third of
 *     its faces' area); mean and SD over the surface, each vertex weighted
 *     by A_i, so that the mean is total mean curvature / area. Vertices on
 *     a boundary, non-manifold or degenerate edge are skipped (counted).
 *   Why EDGE is the default (issue 3 acceptance 4, "mean curvature of a
 *   smoothed sphere surface within 5 % of 1/r"): measured on voxelised
 *   spheres (r = 5, 10, 20 mm; voxels 0.34 x 0.38 x 0.34, 0.52 isotropic
 *   and 0.99 x 0.52 x 0.52 mm) after box 7, marching cubes, correction and
 *   3 Laplacian iterations (the reference surfaces' chain), mean |H| x r is
 *   1.11-1.18 with SPEC, 1.16-1.22 with PARABOLOID and 1.00-1.03 with EDGE
 *   (1.06 at r = 20 on the 0.34 mm grid, where what roughness is left makes
 *   7 % of the area locally concave). The SPEC fit has no linear term and
 *   so turns a tilted n_i (eq. 3.4 next to marching-cubes slivers) into
 *   curvature: with the vertices projected onto the exact sphere it reads
 *   0.89-0.96 on those meshes and 1.6-63 on raw marching-cubes meshes,
 *   where PARABOLOID reads 0.99-1.00 (and on an irregularly triangulated exact
 *   sphere SPEC 0.67, PARABOLOID and EDGE 1.00: test_surface_ops). But the
 *   meshes are not smooth at the vertex scale: uniform Laplacian smoothing
 *   (eq. 3.21) converges to a state where each vertex is the centroid of
 *   its ring, which on a curved surface leaves valence-4/5 vertices about
 *   0.005 mm proud of their ring and valence-7/8 ones sunk (30 iterations
 *   keep it). Both fits read these bumps (PARABOLOID about 1.7/r at
 *   valence 4, 0.86/r at valence 7) and a mean over vertices does not
 *   cancel them; the edge integral does exactly (the signed total mean
 *   curvature / area is 1/r within 0.5 % on these meshes), while roughness
 *   that flips the sign of H (noise; the raw and corrected surfaces of
 *   Table 3.3) still raises mean |H|. The detail chain (box 3, 1
 *   iteration) leaves such roughness: EDGE reads 1.03-1.06 at r = 5,
 *   1.13-1.29 at r = 10 and 1.5-2.0 at r = 20 (SPEC alike).
 * - accuracy (when boundary points of a label are given): E = mean |D| and
 *   its SD, signed mean (correct.h);
 * - topology: closed, consistently oriented, manifold, components, genus;
 *   enclosed volume (divergence theorem) vs the label's voxel volume.
 * SDs are sample SDs (n - 1; the area-weighted SD likewise scaled by
 * n / (n - 1)). */
#ifndef SADDLE_QUALITY_H
#define SADDLE_QUALITY_H

#include <stddef.h>
#include <jansson.h>
#include "correct.h"
#include "error.h"
#include "mesh.h"

typedef enum {
    QUALITY_CURVATURE_EDGE = 0,
    QUALITY_CURVATURE_PARABOLOID = 1,
    QUALITY_CURVATURE_SPEC = 2
} quality_curvature;

typedef struct {
    quality_curvature curvature;    /* estimator, default QUALITY_CURVATURE_EDGE */
} quality_params;

void quality_defaults(quality_params *p);

/* "edge", "paraboloid", "spec"; parse returns 0 on success, -1 otherwise. */
const char *quality_curvature_name(quality_curvature c);
int quality_curvature_parse(const char *s, quality_curvature *c);

typedef struct {
    size_t vertices, faces;
    mesh_topology topo;
    double area_total, area_mean, area_sd;
    double edge_ratio_mean, edge_ratio_sd;
    size_t degenerate_faces;                /* faces with a zero-length edge */
    quality_curvature curvature_estimator;
    double curvature_mean, curvature_sd;    /* of |H|, 1/mm: area-weighted (EDGE) or per vertex */
    size_t curvature_vertices, curvature_skipped;
    int has_accuracy;
    correct_accuracy accuracy;
    int has_voxels;
    size_t label_voxels;
    double voxel_volume;                    /* label voxels x voxel volume, mm^3 */
} quality_report;

/* Per-vertex H (signed; negative where the surface is convex, i.e. curves
 * away from its normal) into H[nv] with the estimator est; ok[nv]
 * (optional) is 1 where it was computed and 0 where the vertex was skipped
 * (H = 0 there). m needs normals (mesh_compute_normals); r (the vertex
 * rings) is needed by the paraboloid fits only and may be NULL for EDGE. */
sd_status quality_vertex_curvature(const mesh *m, const mesh_rings *r, quality_curvature est, double *H,
                                   unsigned char *ok, sd_error *err);

/* Vertex areas: a third of the area of each face around the vertex. */
void quality_vertex_areas(const mesh *m, double *area);

/* All measures of m (normals are computed if missing). pts/npts: boundary
 * points of the label (correct_boundary_points) or NULL/0 for no accuracy.
 * par may be NULL (quality_defaults). */
sd_status quality_compute(mesh *m, const double *pts, size_t npts, const quality_params *par, quality_report *q,
                          sd_error *err);

/* The measures as a JSON object with the keys vertices, faces, closed,
 * oriented, manifold, components, boundary_edges, genus (null unless closed
 * and manifold), area_total, area_mean, area_sd, edge_ratio_mean,
 * edge_ratio_sd, degenerate_faces, curvature_mean, curvature_sd,
 * curvature_vertices, curvature_estimator, accuracy_points, accuracy_mean, accuracy_sd,
 * accuracy_signed_mean, accuracy_max, volume, voxel_volume, label_voxels,
 * volume_ratio (null where not applicable). */
json_t *quality_to_json(const quality_report *q);

#endif
