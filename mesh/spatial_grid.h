/* A uniform grid over points or triangles in millimetres, for nearest-vertex
 * queries (accuracy correction, SPEC §3 step 5; quality accuracy, step 9)
 * and exact point-to-triangle distances (crop, step 8).
 *
 * Cells are cubes of edge `cell` covering the bounding box of the objects;
 * each cell lists (compressed rows) the objects overlapping it (a point: the
 * cell containing it; a triangle: every cell its bounding box touches).
 * A query visits cells in shells of growing Chebyshev radius around the
 * query's cell and stops as soon as the best distance found is no larger
 * than the distance to the nearest unvisited cell, so results are exact
 * (ties: the lowest index wins). Queries outside the box are fine. The grid
 * is immutable after building, so queries may run concurrently. */
#ifndef SADDLE_SPATIAL_GRID_H
#define SADDLE_SPATIAL_GRID_H

#include <stddef.h>
#include <stdint.h>
#include "error.h"

typedef struct {
    double origin[3];       /* lower corner of cell (0,0,0) */
    double cell;            /* cell edge length, mm */
    size_t n[3];            /* cells per axis */
    size_t *start;          /* n0*n1*n2 + 1 offsets into item */
    uint32_t *item;         /* object indices, ascending within a cell */
    size_t count;           /* number of objects */
    const double *v;        /* borrowed: points (3*count) or triangle vertices */
    const uint32_t *f;      /* borrowed: triangles (3*count) or NULL for points */
} sgrid;

/* Index the points pts[3*i..3*i+2], i < n (borrowed: must outlive the grid).
 * Non-finite coordinates are SD_EDATA. n may be 0 (queries find nothing). */
sd_status sgrid_build_points(sgrid *g, const double *pts, size_t n, sd_error *err);

/* Index the triangles f[3*t..3*t+2] (t < nf) over the vertices v (3*nv);
 * both borrowed. */
sd_status sgrid_build_triangles(sgrid *g, const double *v, size_t nv, const uint32_t *f, size_t nf,
                                sd_error *err);

void sgrid_free(sgrid *g);

/* Nearest indexed point to q within max_dist (INFINITY: unbounded).
 * Returns its index and sets *dist2 to the squared distance, or returns
 * SIZE_MAX when there is none within max_dist. */
size_t sgrid_nearest_point(const sgrid *g, const double q[3], double max_dist, double *dist2);

/* Nearest indexed triangle to q within max_dist: exact Euclidean distance
 * to the closed triangle. Returns its index (SIZE_MAX if none), the distance
 * in *dist and, if closest is not NULL, the nearest point of that triangle. */
size_t sgrid_nearest_triangle(const sgrid *g, const double q[3], double max_dist, double *dist,
                              double closest[3]);

/* Squared distance from p to the closed triangle abc and the nearest point
 * (Ericson, Real-Time Collision Detection §5.1.5; degenerate triangles fall
 * back to their edges). */
double point_triangle_dist2(const double p[3], const double a[3], const double b[3], const double c[3],
                            double closest[3]);

#endif
