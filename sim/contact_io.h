/* Files of a contact evaluation (saddle-contact and the peers): a surface
 * read and checked (faces present, millimetre scale), the relative pose and
 * velocities from JSON, and a result as JSON. */
#ifndef SADDLE_CONTACT_IO_H
#define SADDLE_CONTACT_IO_H

#include <jansson.h>

#include "contact.h"
#include "error.h"

/* Largest bounding-box extent accepted, mm: a bone surface over 1 m
 * across is in some other unit. */
#define CONTACT_MAX_EXTENT_MM 1000.0

/* Read a mesh (any format mesh_read knows), require faces and an extent
 * of at most CONTACT_MAX_EXTENT_MM, and build its contact surface. */
sd_status contact_read_surface(const char *path, contact_surface **out, sd_error *err);

/* {"matrix": 4x4 rows, the pose of the MC1 surface frame in the TZ
 * surface frame (x_TZ = M x_MC1), "velocity": [3] mm/s of the MC1 origin
 * in the TZ frame (optional, 0), "angular_velocity": [3] rad/s in the MC1
 * frame (optional, 0)}. The matrix must be rigid to 1e-6 (rotation
 * orthonormal, det +1, last row 0 0 0 1) with a translation under 1 m. */
sd_status contact_read_motion(const char *path, contact_motion *m, sd_error *err);
sd_status contact_motion_from_json(const json_t *root, const char *where, contact_motion *m, sd_error *err);

/* Every output of one result (SPEC §6.1) as a JSON object. */
json_t *contact_result_json(const contact_result *r);
/* The parameters as a JSON object. */
json_t *contact_params_json(const contact_params *p);

#endif
