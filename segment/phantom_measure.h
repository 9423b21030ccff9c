/* Truth integrals of an implicit solid {f < 0}: its volume and the
 * area-weighted moments of its surface (for the PCA frames of SPEC §4),
 * computed independently of any voxel image.
 *
 * Method: a coarse grid of cells (edge `coarse`) over the given box; a cell
 * whose centre value satisfies |f| >= PHANTOM_GRADIENT_BOUND * half-diagonal
 * cannot meet the surface and counts whole (inside) or not at all. Every
 * other cell is split into refine^3 fine cells with f at their corners:
 *  - volume: a fine cell whose 8 corners agree counts whole or not at all;
 *    a mixed one is estimated by jittered stratified sampling (jitter^3
 *    sub-cells, one uniformly random point each, seeded by the cell's
 *    index), which is unbiased whatever the surface's orientation;
 *  - surface: marching tetrahedra (6 tetrahedra per cell along the main
 *    diagonal, consistent across cells, so the surface is closed) with edge
 *    crossings by linear interpolation; the triangles' area, first and
 *    second moments are integrated exactly, and the enclosed volume by the
 *    divergence theorem (a cross-check of the sampled volume). */
#ifndef SADDLE_PHANTOM_MEASURE_H
#define SADDLE_PHANTOM_MEASURE_H

#include <stddef.h>

#include "error.h"
#include "geom.h"

typedef double (*phantom_implicit)(const void *ctx, vec3 p);

typedef struct {
    double coarse;      /* coarse cell edge, mm [0.6] */
    int refine;         /* fine cells per coarse edge [3] */
    int jitter;         /* sub-cells per fine edge for the volume [2] */
} phantom_measure_params;

typedef struct {
    double volume;          /* mm^3, sampled (the truth) */
    double mesh_volume;     /* mm^3, enclosed by the triangulated surface */
    double area;            /* mm^2 */
    vec3 centroid;          /* area-weighted surface centroid */
    mat3 covariance;        /* area-weighted surface covariance about the centroid, mm^2 */
    size_t triangles;
    size_t sampled_cells;   /* mixed fine cells */
} phantom_moments;

void phantom_measure_default(phantom_measure_params *mp);

/* Integrate over the box [lo, hi], which must contain the solid. */
sd_status phantom_measure(phantom_implicit f, const void *ctx, vec3 lo, vec3 hi, const phantom_measure_params *mp,
                          phantom_moments *out, sd_error *err);

/* The frame of SPEC §4 from surface moments: origin = centroid, y = e1,
 * z = e2, x = e3 (eigenvalues descending); y flipped so that toward_minus_y
 * (e.g. the TZ centroid) lies on the -y side, x flipped so that
 * x . x_ref > 0, z = x × y. Returns the frame (columns x, y, z, origin). */
xform phantom_pca_frame(const phantom_moments *m, vec3 toward_minus_y, vec3 x_ref, double eigenvalues[3]);

#endif
