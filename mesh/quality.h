/* Surface quality report (SPEC §3 step 9, thesis Tables 3.2 and 3.3).
 *
 * - triangle area (eq. 3.10): mean and SD over faces;
 * - edge ratio: longest / shortest edge of each face (>= 1; SPEC §9: the
 *   thesis's eq. 3.9 is inverted w.r.t. its Table 3.3); faces with a
 *   zero-length edge are left out and counted;
 * - mean curvature (eq. 3.13-3.18): at each vertex, a frame with z = n_i
 *   (vertex normal, eq. 3.4), x any unit vector perpendicular to it and
 *   y = z x x (eq. 3.16, 3.17); the paraboloid z = p_a x^2 + p_b xy + p_c y^2
 *   + p_d is fitted by least squares (eq. 3.15) to the vertex (the origin of
 *   its frame) and its 1-ring, and H = p_a + p_c (eq. 3.18; for a sphere of
 *   radius r, |H| = 1/r). H does not depend on the choice of x (p_a + p_c is
 *   the trace of the quadratic form). Including the vertex itself pins p_d;
 *   with the 1-ring alone a regular ring (all neighbours at one distance,
 *   e.g. an icosphere) would leave p_a + p_c undetermined. The fit is solved
 *   in coordinates scaled by the mean ring radius with a pseudo-inverse, so
 *   a degenerate ring gives the minimum-norm solution rather than garbage.
 *   Vertices with fewer than 3 neighbours or no normal are skipped (counted).
 *   Reported: mean and SD of |H|;
 * - accuracy (when boundary points of a label are given): E = mean |D| and
 *   its SD, signed mean (correct.h);
 * - topology: closed, consistently oriented, manifold, components, genus;
 *   enclosed volume (divergence theorem) vs the label's voxel volume.
 * SDs are sample SDs (n - 1). */
#ifndef SADDLE_QUALITY_H
#define SADDLE_QUALITY_H

#include <stddef.h>
#include <jansson.h>
#include "correct.h"
#include "error.h"
#include "mesh.h"

typedef struct {
    size_t vertices, faces;
    mesh_topology topo;
    double area_total, area_mean, area_sd;
    double edge_ratio_mean, edge_ratio_sd;
    size_t degenerate_faces;                /* faces with a zero-length edge */
    double curvature_mean, curvature_sd;    /* of |H|, 1/mm */
    size_t curvature_vertices, curvature_skipped;
    int has_accuracy;
    correct_accuracy accuracy;
    int has_voxels;
    size_t label_voxels;
    double voxel_volume;                    /* label voxels x voxel volume, mm^3 */
} quality_report;

/* Per-vertex H (eq. 3.18) into H[nv]; ok[nv] (optional) is 1 where it was
 * computed and 0 where the vertex was skipped (H = 0 there). m needs vertex
 * normals. */
sd_status quality_vertex_curvature(const mesh *m, const mesh_rings *r, double *H, unsigned char *ok,
                                   sd_error *err);

/* All measures of m (normals are computed if missing). pts/npts: boundary
 * points of the label (correct_boundary_points) or NULL/0 for no accuracy. */
sd_status quality_compute(mesh *m, const double *pts, size_t npts, quality_report *q, sd_error *err);

/* The measures as a JSON object with the keys vertices, faces, closed,
 * oriented, manifold, components, boundary_edges, genus (null unless closed
 * and manifold), area_total, area_mean, area_sd, edge_ratio_mean,
 * edge_ratio_sd, degenerate_faces, curvature_mean, curvature_sd,
 * curvature_vertices, accuracy_points, accuracy_mean, accuracy_sd,
 * accuracy_signed_mean, accuracy_max, volume, voxel_volume, label_voxels,
 * volume_ratio (null where not applicable). */
json_t *quality_to_json(const quality_report *q);

#endif
