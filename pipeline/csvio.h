/* CSV tables: '#' lines are comments, the first other line is the header,
 * fields are separated by commas (no quoting: a '"' is an error). */
#ifndef SADDLE_CSVIO_H
#define SADDLE_CSVIO_H

#include <stddef.h>
#include <stdio.h>
#include "error.h"

typedef struct {
    size_t ncols, nrows;
    char **header;      /* ncols names */
    char **cell;        /* nrows*ncols strings, row-major */
    char *text_;        /* storage */
} csv_table;

sd_status csv_read(const char *path, csv_table *t, sd_error *err);
sd_status csv_parse(const char *name, const char *text, size_t len, csv_table *t, sd_error *err);
void csv_free(csv_table *t);

/* Column index of name, or -1. */
long csv_column(const csv_table *t, const char *name);
const char *csv_cell(const csv_table *t, size_t row, size_t col);

/* The cell of a required column as a finite number / string; errors name
 * the file, the line of the row and the column. */
sd_status csv_number(const csv_table *t, const char *where, size_t row, const char *col, double *out, sd_error *err);
sd_status csv_string(const csv_table *t, const char *where, size_t row, const char *col, const char **out, sd_error *err);

/* Numbers in CSV output: shortest form that round-trips a double. */
void csv_put_number(FILE *fp, double x);

#endif
