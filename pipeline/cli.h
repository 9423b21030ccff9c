/* Command-line conventions shared by every saddle-<verb> (SPEC §8):
 * messages "saddle-<verb>: <file>: <what>", exit codes 0/1/2/3. */
#ifndef SADDLE_CLI_H
#define SADDLE_CLI_H

#include "error.h"

/* Print "saddle-<verb>: <err->msg>" to stderr and return err->code (for
 * `return cli_fail(verb, &err);` at the end of main). */
int cli_fail(const char *verb, const sd_error *err);

/* Print "saddle-<verb>: <message>" and a hint to run --help; returns 2. */
int cli_usage(const char *verb, const char *fmt, ...) SD_PRINTF(2, 3);

/* Strict number parsing of an option value: the whole string must be a
 * finite number. Return 0 on success. */
int cli_double(const char *s, double *out);
int cli_long(const char *s, long *out);

/* Parse "a,b,c" into n doubles; returns 0 on success. */
int cli_doubles(const char *s, double *out, int n);

#endif
