/* Ingest of a subject's label volume (SPEC §2): remap the bone labels to
 * the canonical TZ=1, MC1=2, MC2=3, MC3=4 (every other label -> 0), keep
 * the largest 6-connected component per bone, mirror a left hand, pad by
 * one empty voxel. */
#ifndef SADDLE_INGEST_H
#define SADDLE_INGEST_H

#include <jansson.h>
#include <stddef.h>

#include "error.h"
#include "volume.h"

enum { INGEST_TZ = 0, INGEST_MC1, INGEST_MC2, INGEST_MC3, INGEST_BONES };

/* Canonical output label of bone b: b + 1. */
#define INGEST_OUTPUT_LABEL(b) ((b) + 1)

typedef struct {
    int labels[INGEST_BONES];   /* input label of each bone (default 1, 2, 3, 4) */
    int selected[INGEST_BONES]; /* nonzero: bone is kept and must be present (default all) */
    int mirror;                 /* left hand: mirror x -> -x (default 0) */
    size_t pad;                 /* empty voxels added on every side (default 1) */
} ingest_params;

typedef struct {
    size_t voxels;              /* after keeping the largest component */
    double volume_mm3;
    volume_lcc_report lcc;
    double bbox_min[3], bbox_max[3];   /* voxel centres, output mm */
} ingest_bone_summary;

typedef struct {
    size_t dim_in[3], dim_out[3];
    double voxel[3];
    double affine_in[16], affine_out[16];
    int mirrored;
    size_t ignored_voxels;      /* nonzero voxels that are not a selected bone */
    ingest_bone_summary bone[INGEST_BONES];
} ingest_summary;

/* "tz", "mc1", "mc2", "mc3". */
const char *ingest_bone_name(int bone);
/* Bone index of a name, or -1. */
int ingest_bone_index(const char *name);

void ingest_params_default(ingest_params *p);

/* "tz=1,mc1=2": change the input labels of the named bones (the others keep
 * theirs). Labels are 1..65535. SD_EUSAGE on a malformed list. */
sd_status ingest_parse_labels(const char *s, ingest_params *p, sd_error *err);

/* "tz,mc1": exactly these bones are kept and required. */
sd_status ingest_parse_bones(const char *s, ingest_params *p, sd_error *err);

/* "right" or "left". */
sd_status ingest_parse_side(const char *s, ingest_params *p, sd_error *err);

/* Apply a subject.json object: "labels" {"tz": 1, ...} and "side"
 * ("right" | "left"); other keys are left to other stages. where names the
 * file for messages (SD_EDATA). */
sd_status ingest_apply_subject(const json_t *subject, const char *where, ingest_params *p, sd_error *err);

/* Check that the selected bones have distinct labels (SD_EUSAGE). */
sd_status ingest_check_params(const ingest_params *p, sd_error *err);

/* Run the ingest on in (a label volume, or a float volume holding integral
 * labels) into out (a new label volume). name is the input file, for
 * messages: a selected bone without voxels is SD_EDATA. */
sd_status ingest_run(const volume *in, const ingest_params *p, const char *name, volume *out, ingest_summary *sum,
                     sd_error *err);

/* The parameters and summary as JSON objects (new references). */
json_t *ingest_params_json(const ingest_params *p);
json_t *ingest_summary_json(const ingest_summary *s, const ingest_params *p);

#endif
