/* Input checks shared by the surface stages (saddle-correct, -laplace,
 * -dilate, -crop, -quality, -slice): every failure is one line
 * "<file>: <what>" with SD_EDATA for bad data. */
#ifndef SADDLE_SURF_IO_H
#define SADDLE_SURF_IO_H

#include <stddef.h>
#include "error.h"
#include "mesh.h"
#include "volume.h"

/* Read a mesh, validate it (finite coordinates, indices, no repeated vertex
 * in a face) and reject an empty one (no faces). */
sd_status surf_read_mesh(const char *path, mesh *m, sd_error *err);

/* The mesh must be the closed, consistently oriented 2-manifold surface of
 * a solid with outward normals (positive enclosed volume); `why` names the
 * stage's reason for messages. */
sd_status surf_require_closed(const mesh *m, const char *path, const char *why, sd_error *err);

/* Read a label volume and count the voxels of `label` (SD_EDATA if it is
 * not a label volume or the label is absent). count may be NULL. */
sd_status surf_read_labels(const char *path, int label, volume *v, size_t *count, sd_error *err);

/* Prefix err's message with "<path>: " (for library messages that name
 * no file). */
void surf_error_prefix(sd_error *err, const char *path);

/* Signed enclosed volume (divergence theorem; meaningful for a closed,
 * outward-oriented mesh) and area, without topology checks. */
void surf_volume_area(const mesh *m, double *volume, double *area);

/* |det| of the affine's 3x3 part: the volume of one voxel, mm^3. */
double surf_voxel_volume(const volume *v);

#endif
