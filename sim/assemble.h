/* Model assembly (thesis §3.5; SPEC §5): one self-contained model per
 * subject, in the file format documented in model.h.
 *
 *   bodies       frames of TZ, MC1, MC2, MC3 (frame -> reference-image mm)
 *                from saddle-frame; display surfaces = the reference bones
 *                in their own frames, x_B = F_B^-1 x_ref
 *   contact      cartilage patches (detail-image mm) into their body frames:
 *                x_TZ = F_TZ^-1 P_TZ x_detail, x_MC1 = F_MC1^-1 P_MC1 x_detail
 *                (P: detail -> reference pose of saddle-pose)
 *   reference    MC1 in TZ at the reference posture: F_TZ^-1 F_MC1
 *   MC1 body     a cylinder (eq. 3.66 with its swapped formulas corrected):
 *                m = rho pi r^2 h, I_yy = m r^2 / 2 (long axis y),
 *                I_xx = I_zz = m (3 r^2 + h^2) / 12; gravity along -y_TZ
 *   elements     contact, ligament, muscle constants and the attachment
 *                tables (SPEC §6), integrator constants (SPEC §7.2)
 *
 * MC1 attachment shift (option): SPEC §6.4 gives the distal attachments in
 * the thesis's MC1 frame, whose origin is the centroid of the part of MC1
 * its reference image held; on a subject whose MC1 is longer or shorter
 * that origin sits elsewhere along the bone, and the same numbers land up
 * or down the shaft. Every distal point (ligaments and muscles) can be
 * moved by a length along y_MC1, given, or fitted ("auto") so that the
 * ligament lengths at the reference pose come nearest the thesis's rest
 * lengths (Table B.1, data/literature.json ligament_l0_mm) in least
 * squares. On the phantom (a whole MC1) the fit is -9.4 mm and takes the
 * lengths from 9.2 mm rms off the thesis's to 2.5 mm.
 *
 * TZ attachment shift (option): SPEC §6.4 gives the proximal attachments
 * in the thesis's TZ frame, whose origin is the centre of the convex
 * circle, r below the articular apex (SPEC §4: the apex lies at y = r).
 * The thesis's table puts the proximal points of 7 of its 11 muscle
 * strings at y = 23.32 mm, where they pass the joint, and its TZ ligaments
 * attach at the articular margin at y = 22.5-24.0 mm (eq. 3.61: on the
 * bone): its apex lies near y = 23.32. On a subject whose r differs, the
 * same numbers lie r - 23.32 off the joint (on the real-anatomy sample,
 * r = 5.7 mm: 17.7 mm distal, inside MC1). Every proximal point (ligaments
 * and muscles) can be moved along y_TZ by a length, given, or "apex": r of
 * the TZ frame minus the thesis's level (data/literature.json
 * tz_joint_level_mm), so that the points keep their place relative to the
 * joint surface. It is applied before the MC1 shift, whose fit uses the
 * lengths.
 *
 * Each ligament attachment is located on the reference bones: proximal
 * points against the nearest of TZ, MC2, MC3 (all fixed, in the TZ frame),
 * distal points against MC1, and the gaps reported (a ligament attaches on
 * bone, so a gap of several mm says the table's frames do not fit these
 * bones). Optionally (SPEC §4, last bullet) each attachment is snapped to
 * that nearest point.
 *
 * Units: mm, N, s, rad; mass in t, inertia in t mm^2. */
#ifndef SADDLE_ASSEMBLE_H
#define SADDLE_ASSEMBLE_H

#include <stddef.h>
#include <jansson.h>

#include "contact.h"
#include "error.h"
#include "geom.h"
#include "ligament.h"
#include "mesh.h"
#include "model.h"
#include "muscle.h"
#include "tables.h"

enum { ASM_TZ = 0, ASM_MC1 = 1, ASM_MC2 = 2, ASM_MC3 = 3, ASM_BONES = 4 };

/* Lower-case bone names in ASM_* order: "tz", "mc1", "mc2", "mc3". */
extern const char *const assemble_bone_names[ASM_BONES];

/* Largest deviation from a rigid motion accepted in a frame or pose
 * (xform_rigid_error). */
#define ASSEMBLE_RIGID_TOL 1e-6

typedef struct {
    const char *frames;             /* saddle-frame output */
    const char *pose[2];            /* [ASM_TZ], [ASM_MC1]: saddle-pose outputs */
    const char *cartilage[2];       /* cropped cartilage patches, detail-image mm */
    const char *bone[ASM_BONES];    /* reference bone surfaces, reference-image mm */
    const char *constants;          /* data/constants.json */
    const char *ligaments, *muscles;/* data/ligaments.csv, data/muscles.csv */
    const char *literature;         /* data/literature.json (only for the shifts "auto" and "apex") */
} assemble_inputs;

typedef struct {
    double gravity;                 /* mm/s^2 along -y of the TZ frame; NAN: the constants' value */
    int snap;                       /* move ligament attachments onto the bones */
    double cartilage_thickness;     /* mm, each layer (the dilation of SPEC §3 step 7) [1.2] */
    double mc1_shift;               /* mm along y_MC1 added to every distal attachment [0: SPEC as is] */
    int mc1_shift_auto;             /* fit the shift to Table B.1 instead (see above) */
    double tz_shift;                /* mm along y_TZ added to every proximal attachment [0: SPEC as is] */
    int tz_shift_apex;              /* r - the thesis's joint level instead (see above) */
} assemble_options;

/* A ligament string against the bones: each end as given (after the MC1
 * shift), the nearest bone point and the distance to it (what --snap moves). */
typedef struct {
    int prox_bone;                  /* ASM_TZ, ASM_MC2 or ASM_MC3 */
    double prox_moved, dist_moved;  /* mm */
    double prox_from[3], dist_from[3];
    double prox_to[3], dist_to[3];  /* the nearest points */
} assemble_snap;

/* A gap beyond this (mm) between a ligament attachment and its bone is
 * reported as a warning by saddle-assemble. */
#define ASM_ATTACHMENT_GAP_WARN 5.0

typedef struct {
    xform frame[ASM_BONES];         /* body frame -> reference-image mm */
    xform pose[2];                  /* detail -> reference, TZ and MC1 */
    xform reference_pose;           /* MC1 frame -> TZ frame, F_TZ^-1 F_MC1 */
    mesh cartilage[2];              /* TZ patch in the TZ frame, MC1 patch in the MC1 frame */
    mesh bone[ASM_BONES];           /* each in its own frame */
    body_params body;
    double cylinder[3];             /* density kg/m^3, diameter mm, height mm */
    integrator_params integrator;
    contact_params contact;
    double cartilage_thickness;     /* mm, each layer: the bones meet at a penetration of twice it */
    ligament_params ligament;
    ligament_row *lig;
    size_t n_lig;
    assemble_snap *snap;            /* per ligament string: its ends against the bones */
    int snapped;                    /* the attachments were moved onto the bones */
    muscle_params muscle;
    muscle_row *mus;
    size_t n_mus;
    /* the MC1 attachment shift applied, and the ligament lengths at the
     * reference pose against Table B.1 (rms over the ligaments found
     * there, NAN without the table) before and after it */
    double mc1_shift;
    int mc1_shift_auto;
    double l0_rms_before, l0_rms_after;
    size_t l0_compared;
    /* the TZ attachment shift applied; for "apex", the TZ frame's r and
     * the thesis's joint level it came from (NAN otherwise) */
    double tz_shift;
    int tz_shift_apex;
    double tz_r, tz_level;
} assemble_model;

/* MC1 as a homogeneous cylinder of density rho (kg/m^3), diameter d and
 * height h (mm) with its long axis along y (eq. 3.66, corrected): mass in
 * t, principal moments about the frame axes at the centre in t mm^2. */
void assemble_cylinder(double rho, double d, double h, double *mass, vec3 *inertia);

/* The "matrix" of the bones TZ, MC1, MC2, MC3 of a saddle-frame file;
 * SD_EDATA naming the file and the bone when missing or not rigid. */
sd_status assemble_read_frames(const char *path, xform frame[ASM_BONES], sd_error *err);

/* The TZ frame's convex radius r ("TZ": {"r"}) of a saddle-frame file;
 * SD_EDATA when missing or not a positive length. */
sd_status assemble_read_tz_radius(const char *path, double *r, sd_error *err);

/* The "matrix" of a saddle-pose file (x_ref = M x_detail), rigid. */
sd_status assemble_read_pose(const char *path, xform *pose, sd_error *err);

/* Read a surface (faces required, at most 1 m across, as contact_io.h)
 * and map it by the rigid motion to_body into its body frame. */
sd_status assemble_read_surface(const char *path, xform to_body, mesh *out, sd_error *err);

/* The shift along y_MC1 that brings the lengths |prox_i - (R (dist_i +
 * s y) + t)| of the n ligament strings at the reference pose (R, t: MC1 in
 * TZ) nearest l0[i] in least squares (l0[i] NAN: not compared). The search
 * covers |s| <= 40 mm (a scan at 0.25 mm, then golden sections). */
double assemble_fit_mc1_shift(const ligament_row *lig, const double *l0, size_t n, xform pose);

/* Read every input and compute the model. On failure nothing is kept. */
sd_status assemble_build(const assemble_inputs *in, const assemble_options *opt, assemble_model *m, sd_error *err);
void assemble_free(assemble_model *m);

/* The contact of the two cartilage patches at the reference pose (at rest,
 * in m->contact's mode: two-pass by default). */
sd_status assemble_reference_contact(const assemble_model *m, contact_result *total, contact_result pass[2],
                                     sd_error *err);

/* File names of the surfaces beside model.json, in the order of the
 * model's bodies and then the contact: "tz.ply", "mc1.ply", "mc2.ply",
 * "mc3.ply", "tz-cartilage.ply", "mc1-cartilage.ply". */
#define ASSEMBLE_SURFACES 6
extern const char *const assemble_surface_names[ASSEMBLE_SURFACES];

/* Write the six surfaces (binary PLY, each atomically) into dir. */
sd_status assemble_write_surfaces(const assemble_model *m, const char *dir, sd_error *err);

/* The model document of model.h for subject (names the surface files). */
json_t *assemble_model_json(const assemble_model *m, const char *subject);

/* Read a written model back with model_load (model.h) and check that it
 * holds what was assembled: reference pose, MC1 body, attachments, and the
 * contact at the reference pose equal to `expected` (a round trip through
 * the files is exact: doubles are written with 17 digits and as binary
 * PLY). *deviation gets the largest relative difference found; SD_EFAIL
 * naming model_path and the entry when one exceeds 1e-12. */
sd_status assemble_verify(const assemble_model *m, const char *model_path, const contact_result *expected,
                          double *deviation, sd_error *err);

/* Report figures: parameters, mass and inertia, snapping. */
json_t *assemble_body_json(const assemble_model *m);
json_t *assemble_snap_json(const assemble_model *m);
/* How many ligament ends lie more than limit mm from their bones; the
 * largest gap (mm, 0 without ligaments), its string and end (0 proximal,
 * 1 distal). */
size_t assemble_attachment_gaps(const assemble_model *m, double limit, double *gap, size_t *which, int *end);

/* The shift applied and the lengths against Table B.1, for the report. */
json_t *assemble_shift_json(const assemble_model *m);
/* The TZ attachment shift applied, for the report. */
json_t *assemble_tz_shift_json(const assemble_model *m);

#endif
