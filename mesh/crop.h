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
 * lowest face index) is kept. In CROP_DISTANCE mode that component, the
 * contact zone, is then grown (crop_grow) over the adjacent faces that face
 * the same way: faces whose normal is within grow_angle (default 50
 * degrees) of the contact zone's area-weighted mean normal, reached from it
 * through such faces within grow_distance along the surface (default 2 x
 * distance). Vertices are compacted in their original order. The result is
 * an open patch.
 *
 * Why the growth (issue 3 acceptance 5): SPEC §3 step 8's rule alone keeps
 * what lies opposite the other bone in the detail image's posture. On the
 * phantom the detail image has MC1 flexed 15 degrees, so its base has slid
 * about 5 mm along the TZ saddle and the 4 mm rule covers only 73-80 % of
 * the saddle of SPEC §10 (|x| <= 7, |z| <= 8 mm): its far corner lies 8.8 mm
 * from MC1 while the TZ block's sides, 3 mm and more below the saddle's
 * rim, come within 5.4 mm, so no distance threshold covers the one without
 * taking the other (to the opposing cartilage instead of the bone: 7.7 and
 * 4.3 mm). The articular facet is the smooth cap around the contact zone
 * that faces the joint, and it ends at the rim where the surface turns
 * away: the saddle's normals stay within 46 degrees (99th percentile) of
 * the contact zone's mean normal, the block's sides are 57 degrees and more
 * (1st percentile 65), MC1's shaft 66 degrees and more. With the growth
 * the TZ patch covers the whole SPEC §10 saddle (phantom seeds 1 and 2) and
 * stays on the top; MC1's patch does not change (its base is opposite the
 * TZ in any posture); on the OpenSim bones the patches grow by 4 and 3 %.
 * grow_angle = 0 gives SPEC's rule alone. */
#ifndef SADDLE_CROP_H
#define SADDLE_CROP_H

#include <stddef.h>
#include "error.h"
#include "mesh.h"

typedef enum { CROP_DISTANCE = 0, CROP_BOX = 1, CROP_SPHERE = 2 } crop_mode;

#define CROP_GROW_ANGLE 50.0        /* degrees */
#define CROP_GROW_DISTANCE 2.0      /* x distance */

typedef struct {
    crop_mode mode;
    double distance;        /* mm, CROP_DISTANCE (default 4) */
    double grow_angle;      /* degrees, CROP_DISTANCE; 0: no growth (SPEC's rule alone) */
    double grow_distance;   /* mm along the surface; < 0: CROP_GROW_DISTANCE x distance */
    double box[6];          /* x0 y0 z0 x1 y1 z1, CROP_BOX */
    double sphere[4];       /* cx cy cz r, CROP_SPHERE */
} crop_params;

typedef struct {
    size_t faces_in, selected, kept;        /* faces: input, passing the criterion, final */
    size_t vertices_kept;
    size_t components;                      /* components among the selected faces */
    size_t dropped_faces;                   /* selected but not in the largest component */
    size_t contact_faces;                   /* the largest component before growing (distance mode) */
    size_t grown_faces;                     /* faces added by crop_grow */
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

/* Grow the patch keep[] (the contact zone) over the faces whose normal is
 * within angle_deg of its area-weighted mean normal and that are reached
 * from it through such faces (edge-adjacent) within max_dist, measured
 * along centroid-to-centroid steps. Adds to keep[]; *grown = faces added.
 * Does nothing if angle_deg or max_dist is not positive. */
sd_status crop_grow(const mesh *m, unsigned char *keep, double angle_deg, double max_dist, size_t *grown,
                    sd_error *err);

/* New mesh of the faces with keep[t] != 0 and the vertices they use
 * (original order). */
sd_status crop_extract(const mesh *m, const unsigned char *keep, mesh *out, sd_error *err);

#endif
