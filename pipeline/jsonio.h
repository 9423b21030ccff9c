/* JSON through jansson: validated reads and atomic, deterministic writes. */
#ifndef SADDLE_JSONIO_H
#define SADDLE_JSONIO_H

#include <jansson.h>
#include "error.h"

/* Parse a JSON file; the top level must be an object. */
sd_status jsonio_read(const char *path, json_t **out, sd_error *err);

/* Parse a JSON text held in memory (what the fuzz target drives). name is
 * used in messages. The top level must be an object. */
sd_status jsonio_parse(const char *name, const char *text, size_t len, json_t **out, sd_error *err);

/* Write with two-space indent, keys in insertion order, reals with 17
 * significant digits (so doubles round-trip), to a temporary file + rename. */
sd_status jsonio_write(const char *path, const json_t *root, sd_error *err);

/* Typed getters. `where` names the file for messages. A missing key gives
 * SD_EDATA unless the *_opt variant is used (which leaves *out untouched). */
sd_status jsonio_number(const json_t *obj, const char *key, double *out, const char *where, sd_error *err);
sd_status jsonio_number_opt(const json_t *obj, const char *key, double *out, const char *where, sd_error *err);
sd_status jsonio_string(const json_t *obj, const char *key, const char **out, const char *where, sd_error *err);
sd_status jsonio_vector(const json_t *arr, double *out, size_t n, const char *what, const char *where, sd_error *err);

/* A 4x4 matrix as an array of 4 rows of 4 numbers, row-major into m[16]. */
sd_status jsonio_matrix4(const json_t *obj, const char *key, double m[16], const char *where, sd_error *err);
json_t *jsonio_from_matrix4(const double m[16]);
json_t *jsonio_from_vector(const double *v, size_t n);

#endif
