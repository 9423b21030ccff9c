/* Crop a cartilage surface to its articular patch (SPEC §3 step 8).
 *
 * Selection of faces, one of:
 * - CROP_DISTANCE (default): faces whose distance to the opposing bone's
 *   surface is below `distance` (SPEC: 4 mm). The distance of a face is the
 *   exact Euclidean distance from its centroid to the nearest point of the
 *   opposing triangles (point-triangle distance through a uniform grid,
 *   spatial_grid.h), so it does not depend on how the opposing surface is
 *   triangulated;
 * - CROP_BOX: faces whose centroid lies in the axis-aligned box
 *   lo..hi (mm, the coordinates of the image the surfaces were made from);
 * - CROP_SPHERE: faces whose centroid lies in the sphere (centre, radius).
 * Then the largest connected component of the selected faces (connected
 * through shared edges; size = face count, ties: the component with the
 * lowest face index) is kept and vertices are compacted in their original
 * order. The result is an open patch. */
#ifndef SADDLE_CROP_H
#define SADDLE_CROP_H

#include <stddef.h>
#include "error.h"
#include "mesh.h"

typedef enum { CROP_DISTANCE = 0, CROP_BOX = 1, CROP_SPHERE = 2 } crop_mode;

typedef struct {
    crop_mode mode;
    double distance;        /* mm, CROP_DISTANCE (default 4) */
    double box[6];          /* x0 y0 z0 x1 y1 z1, CROP_BOX */
    double sphere[4];       /* cx cy cz r, CROP_SPHERE */
} crop_params;

typedef struct {
    size_t faces_in, selected, kept;        /* faces: input, passing the criterion, final */
    size_t vertices_kept;
    size_t components;                      /* components among the selected faces */
    size_t dropped_faces;                   /* selected but not in the largest component */
    double area_kept;                       /* mm^2 */
    double min_distance;                    /* smallest face distance to the opposing surface (distance mode) */
} crop_report;

void crop_defaults(crop_params *p);

/* Crop `in` into `out` (allocated here). `opposing` is needed for
 * CROP_DISTANCE only (may be NULL otherwise). An empty selection is
 * SD_EDATA ("crop: no face within ..."). rep may be NULL. */
sd_status crop_mesh(const mesh *in, const mesh *opposing, const crop_params *p, mesh *out, crop_report *rep,
                    sd_error *err);

/* The largest edge-connected component of the faces with keep[t] != 0:
 * keep is rewritten to 1 for faces of that component and 0 otherwise.
 * Returns the number of components found in *components. */
sd_status crop_largest_component(const mesh *m, unsigned char *keep, size_t *components, sd_error *err);

/* New mesh of the faces with keep[t] != 0 and the vertices they use
 * (original order). */
sd_status crop_extract(const mesh *m, const unsigned char *keep, mesh *out, sd_error *err);

#endif
