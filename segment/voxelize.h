/* Voxelisation of closed triangle meshes into a label volume (SPEC §10):
 * real bone meshes plus optional rigid motions become reference and detail
 * images at any voxel size, field of view and (oblique) orientation.
 *
 * Inside test: the mesh is mapped into the grid's continuous voxel index
 * space (so an oblique or anisotropic grid costs nothing extra) and every
 * sample line along the i axis is intersected with the triangles. The
 * point-in-projected-triangle test is exact (vertex positions quantised to
 * 2^-20 voxel, 128-bit integer orientation tests) with a simulation-of-
 * simplicity tie-break, so a line through a vertex or along an edge meets
 * the surface exactly as often as a slightly shifted line would: shared
 * edges and vertices are never counted twice or missed. Signed crossings
 * give the winding number along the line; a sample is inside where it is
 * not zero, and a sample exactly on a crossing counts as before it. So
 * every sample (i, j, k) is classified exactly as the point
 * (i - d, j + e, k + e^2), d >> e >> e^2 infinitesimal (up to the 2^-20
 * voxel quantisation and round-off of the crossing position). Cost:
 * O(crossings + samples in each mesh's bounding box). */
#ifndef SADDLE_VOXELIZE_H
#define SADDLE_VOXELIZE_H

#include <jansson.h>
#include <stddef.h>

#include "error.h"
#include "mesh.h"
#include "volume.h"

typedef struct {
    const mesh *mesh;       /* closed, oriented, manifold; mm */
    const char *name;       /* its file, for messages */
    int label;              /* 1 .. 65535 */
    int has_motion;
    double motion[16];      /* rigid 4x4 row-major, applied to the mesh first */
} voxelize_item;

typedef struct {
    double mesh_volume;     /* enclosed volume of the mesh, mm^3 (> 0 when outward) */
    double mesh_area;       /* mm^2 */
    size_t inside;          /* voxels labelled by this mesh */
    size_t overwritten;     /* of those, voxels an earlier mesh had given another label */
} voxelize_stats;

#define VOXELIZE_MAX_SUPERSAMPLE 16
#define VOXELIZE_RIGID_TOL 1e-6

/* SD_EDATA "<name>: not closed (K boundary edges)", "...: not manifold
 * (...)", "...: not consistently oriented", or a mesh_validate failure.
 * t (may be NULL) receives the topology. */
sd_status voxelize_check_mesh(const mesh *m, const char *name, mesh_topology *t, sd_error *err);

/* A rigid motion from a JSON file {"matrix": 4x4 row-major}; rotation
 * error and last row within VOXELIZE_RIGID_TOL of a rigid transform. */
sd_status voxelize_read_motion(const char *path, double m[16], sd_error *err);

/* An output grid from a JSON object {"affine": 4x4 voxel -> mm, "dim":
 * [nx, ny, nz]}: finite, affine last row 0 0 0 1, non-singular. */
sd_status voxelize_grid_from_json(const json_t *root, const char *where, size_t dim[3], double affine[16],
                                  sd_error *err);

/* Bounding box (mm) of all items after their motions. */
void voxelize_bounds(const voxelize_item *items, size_t n, double lo[3], double hi[3]);

/* The axis-aligned grid of voxel size vox covering the box lo..hi: the
 * first voxel's centre is lo + vox/2, dim = ceil((hi - lo) / vox). */
sd_status voxelize_grid_box(const double lo[3], const double hi[3], const double vox[3], size_t dim[3],
                            double affine[16], sd_error *err);

/* Label the voxels of out (a VOLUME_LABEL volume whose dim and affine are
 * the grid) inside each item's mesh, in order, so a later label wins where
 * meshes overlap. supersample N (1 .. VOXELIZE_MAX_SUPERSAMPLE): N^3
 * samples on a regular sub-grid per voxel, the voxel is labelled when at
 * least half of them are inside (N = 1: the voxel centre). stats has n
 * entries (may be NULL); *overlap (may be NULL) counts overwritten voxels.
 * Meshes are checked with voxelize_check_mesh first. */
sd_status voxelize_run(const voxelize_item *items, size_t n, int supersample, volume *out, voxelize_stats *stats,
                       size_t *overlap, sd_error *err);

#endif
