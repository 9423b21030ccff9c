/* The literature tables of data/ (SPEC §6.4) and the constants of SPEC §6
 * (data/constants.json), read and checked against their units. */
#ifndef SADDLE_TABLES_H
#define SADDLE_TABLES_H

#include <stddef.h>
#include <jansson.h>
#include "error.h"

typedef struct {
    char name[16];      /* string name, e.g. "sAOL1" */
    char group[16];     /* ligament the string belongs to, e.g. "sAOL" */
    int strings;        /* strings of that ligament (each gets csa/strings) */
    double prox[3];     /* TZ frame, mm */
    double dist[3];     /* MC1 frame, mm */
    double csa;         /* mm^2, of the whole ligament */
} ligament_row;

typedef struct {
    char name[16];      /* string name, e.g. "AD1" */
    char muscle[16];    /* muscle whose activation it takes, e.g. "AD" */
    char pair[16];      /* two-string pair sharing one strain, or "" */
    double prox[3];     /* TZ frame, mm */
    double dist[3];     /* MC1 frame, mm */
    double pcsa;        /* mm^2 of this string */
    double l0;          /* optimum length, mm */
    double ia;          /* architecture index, 0 < i_a < 1 */
} muscle_row;

sd_status ligament_table_read(const char *path, ligament_row **rows, size_t *n, sd_error *err);
sd_status muscle_table_read(const char *path, muscle_row **rows, size_t *n, sd_error *err);

/* constants.json: constants_value(root, "contact", "youngs_modulus", "MPa")
 * returns the value when the entry exists and its unit is exactly unit. */
sd_status constants_read(const char *path, json_t **root, sd_error *err);
sd_status constants_value(const json_t *root, const char *section, const char *key, const char *unit,
                          double *out, const char *where, sd_error *err);

/* The data directory: $SADDLE_DATA if set, else the source tree's data/. */
const char *tables_data_dir(void);

#endif
