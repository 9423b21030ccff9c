/* Isosurface of a float volume by marching cubes (SPEC §3 step 3, thesis
 * §3.2.1, eq. 3.5 and 3.19).
 *
 * Algorithm: Marching Cubes 33 of Lewiner et al. (J. Graphics Tools 8(2),
 * 2003) -- the method of scikit-image's measure.marching_cubes(method=
 * 'lewiner') -- with its case and tiling tables (mc33_tables.c, ported from
 * scikit-image; see scripts/gen-mc33-tables). Ambiguous faces are resolved
 * by the asymptotic decider, identically in the two cells that share the
 * face, and the cell interior by Lewiner's interior test, so the surface is
 * closed, 2-manifold and consistently oriented. Where this differs from
 * scikit-image (0.19): a tie of the asymptotic decider when some grid value
 * equals the level (resolved as one perturbation of the whole grid), and
 * two of Lewiner's tunnel tilings meeting on a face (a double wall that
 * scikit-image leaves non-manifold; opened here). Box-filtered label
 * volumes have no value at the level 0.5, and double walls were seen only
 * on unsmoothed (n = 1) binary noise. A grid point counts as
 * inside when its value is > level (a value equal to the level is outside,
 * everywhere). Edge crossings are linearly interpolated; one vertex per
 * crossed grid edge (shared between cells), plus one interior vertex in the
 * cells whose tiling needs it. Crossings are kept at least ISO_EDGE_EPS of
 * an edge away from the grid points, so that no two vertices coincide and
 * no triangle is degenerate.
 *
 * A grid point above the level on the volume's border would leave the
 * surface open: the volume is then treated as padded by one layer of grid
 * points of value min(0, level - 1) (SPEC §2), and this is reported.
 *
 * Vertices are mapped through the volume's affine to millimetres (eq. 3.19
 * is the special case of a diagonal affine); faces are wound
 * counter-clockwise seen from outside (normals point toward lower values,
 * out of the bone), also when the affine is a reflection (det < 0). */
#ifndef SADDLE_ISOSURFACE_H
#define SADDLE_ISOSURFACE_H

#include <stddef.h>

#include "error.h"
#include "mesh.h"
#include "volume.h"

#define ISO_EDGE_EPS 1e-6   /* minimum distance of a vertex from a grid point, in edge lengths */

typedef struct {
    long lo[3], hi[3];          /* grid points processed: [lo, hi] inclusive, input index space (-1 / n when padded) */
    size_t inside;              /* grid points above the level */
    size_t cells;               /* cells of the processed box */
    size_t active_cells;        /* cells the surface passes through */
    size_t equal;               /* grid points equal to the level (they count as outside) */
    size_t face_tests;          /* ambiguous faces decided (asymptotic decider) */
    size_t face_ties;           /* of which ties (saddle at the level; see isosurface.c) */
    size_t interior_tests;      /* interior ambiguities decided */
    size_t interior_vertices;   /* cells that needed an interior vertex */
    size_t double_walls;        /* grid faces where two tunnel tilings met (opened, see isosurface.c) */
    size_t impossible_cells;    /* case-13 cells with inconsistent face decisions (left empty; never seen) */
    int padded;                 /* the border had points above the level (see above) */
    int reflected;              /* affine determinant < 0: winding flipped */
} iso_info;

/* Marching cubes on a FLOAT (or LABEL, values taken as numbers) volume.
 * name is used in messages. Errors: SD_EDATA for a non-finite value
 * ("<name>: non-finite value at voxel (i, j, k)") or no grid point above
 * the level ("<name>: no voxel above level L"); SD_EFAIL for memory. On
 * success out holds a new mesh (vertices in mm). info may be NULL. */
sd_status iso_extract(const volume *v, double level, const char *name, mesh *out, iso_info *info, sd_error *err);

/* The same on a bare float array (i fastest), vertices in index space
 * (no affine, no reflection handling). For tests and benchmarks. */
sd_status iso_extract_grid(const float *data, const size_t dim[3], double level, const char *name, mesh *out,
                           iso_info *info, sd_error *err);

#endif
