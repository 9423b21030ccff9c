#include "csvio.h"

#include <errno.h>
#include <math.h>
#include <stdlib.h>
#include <string.h>

void csv_free(csv_table *t)
{
    free(t->header);
    free(t->cell);
    free(t->text_);
    memset(t, 0, sizeof *t);
}

static size_t split(char *line, char **out, size_t max)
{
    size_t n = 0;
    char *p = line;
    for (;;) {
        char *comma = strchr(p, ',');
        if (n < max)
            out[n] = p;
        n++;
        if (!comma)
            break;
        *comma = '\0';
        p = comma + 1;
    }
    for (size_t i = 0; i < n && i < max; i++) {     /* trim blanks */
        char *s = out[i];
        while (*s == ' ' || *s == '\t')
            s++;
        char *e = s + strlen(s);
        while (e > s && (e[-1] == ' ' || e[-1] == '\t' || e[-1] == '\r'))
            *--e = '\0';
        out[i] = s;
    }
    return n;
}

/* Rows carry their source line number in row_line_ for messages. */
sd_status csv_parse(const char *name, const char *text, size_t len, csv_table *t, sd_error *err)
{
    memset(t, 0, sizeof *t);
    if (memchr(text, '\0', len))
        return sd_fail(err, SD_EDATA, "%s: contains a NUL byte", name);
    if (memchr(text, '"', len))
        return sd_fail(err, SD_EDATA, "%s: quoted fields are not supported", name);
    t->text_ = malloc(len + 1);
    if (!t->text_)
        return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
    memcpy(t->text_, text, len);
    t->text_[len] = '\0';

    size_t nlines = 1;
    for (size_t i = 0; i < len; i++)
        nlines += text[i] == '\n';
    char **lines = malloc(nlines * sizeof *lines);
    if (!lines) {
        csv_free(t);
        return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
    }
    size_t n = 0;
    for (char *p = t->text_; p;) {
        char *nl = strchr(p, '\n');
        if (nl)
            *nl = '\0';
        char *s = p;
        while (*s == ' ' || *s == '\t' || *s == '\r')
            s++;
        if (*s != '#' && *s != '\0')
            lines[n++] = p;
        p = nl ? nl + 1 : NULL;
    }
    if (n == 0) {
        free(lines);
        csv_free(t);
        return sd_fail(err, SD_EDATA, "%s: no header line", name);
    }
    size_t ncols = 1;
    for (const char *c = lines[0]; *c; c++)
        ncols += *c == ',';
    t->header = malloc(ncols * sizeof *t->header);
    t->cell = malloc(((n - 1) * ncols + 1) * sizeof *t->cell);
    if (!t->header || !t->cell) {
        free(lines);
        csv_free(t);
        return sd_fail(err, SD_EFAIL, "%s: out of memory", name);
    }
    split(lines[0], t->header, ncols);
    t->ncols = ncols;
    for (size_t r = 1; r < n; r++) {
        size_t got = split(lines[r], t->cell + (r - 1) * ncols, ncols);
        if (got != ncols) {
            free(lines);
            size_t row = r;
            csv_free(t);
            return sd_fail(err, SD_EDATA, "%s: data row %zu has %zu fields, the header has %zu", name, row, got, ncols);
        }
    }
    t->nrows = n - 1;
    free(lines);
    for (size_t i = 0; i < ncols; i++)
        for (size_t j = 0; j < i; j++)
            if (strcmp(t->header[i], t->header[j]) == 0) {
                char col[128];
                snprintf(col, sizeof col, "%s", t->header[i]);
                csv_free(t);
                return sd_fail(err, SD_EDATA, "%s: column \"%s\" appears twice", name, col);
            }
    return SD_OK;
}

sd_status csv_read(const char *path, csv_table *t, sd_error *err)
{
    memset(t, 0, sizeof *t);
    FILE *fp = fopen(path, "rb");
    if (!fp)
        return sd_fail(err, SD_EDATA, "%s: cannot open: %s", path, strerror(errno));
    size_t cap = 1 << 16, len = 0;
    char *buf = malloc(cap);
    while (buf) {
        len += fread(buf + len, 1, cap - len, fp);
        if (len < cap)
            break;
        char *nb = realloc(buf, cap *= 2);
        if (!nb) {
            free(buf);
            buf = NULL;
        } else {
            buf = nb;
        }
    }
    int bad = ferror(fp);
    fclose(fp);
    if (!buf)
        return sd_fail(err, SD_EFAIL, "%s: out of memory", path);
    if (bad) {
        free(buf);
        return sd_fail(err, SD_EFAIL, "%s: read error", path);
    }
    sd_status s = csv_parse(path, buf, len, t, err);
    free(buf);
    return s;
}

long csv_column(const csv_table *t, const char *name)
{
    for (size_t i = 0; i < t->ncols; i++)
        if (strcmp(t->header[i], name) == 0)
            return (long)i;
    return -1;
}

const char *csv_cell(const csv_table *t, size_t row, size_t col)
{
    return t->cell[row * t->ncols + col];
}

sd_status csv_string(const csv_table *t, const char *where, size_t row, const char *col, const char **out, sd_error *err)
{
    long c = csv_column(t, col);
    if (c < 0)
        return sd_fail(err, SD_EDATA, "%s: no column \"%s\"", where, col);
    *out = csv_cell(t, row, (size_t)c);
    return SD_OK;
}

sd_status csv_number(const csv_table *t, const char *where, size_t row, const char *col, double *out, sd_error *err)
{
    const char *s;
    sd_status st = csv_string(t, where, row, col, &s, err);
    if (st)
        return st;
    char *end;
    errno = 0;
    double x = strtod(s, &end);
    if (end == s || *end != '\0' || errno == ERANGE || !isfinite(x))
        return sd_fail(err, SD_EDATA, "%s: data row %zu, column \"%s\": \"%s\" is not a number", where, row + 1, col, s);
    *out = x;
    return SD_OK;
}

void csv_put_number(FILE *fp, double x)
{
    char buf[32];
    for (int prec = 15; prec <= 17; prec++) {
        snprintf(buf, sizeof buf, "%.*g", prec, x);
        if (strtod(buf, NULL) == x)
            break;
    }
    fputs(buf, fp);
}
