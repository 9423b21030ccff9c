/* Errors as values: every library function returns an sd_status and, on
 * failure, fills an sd_error with one line "<file>: <what is wrong>".
 * A stage's main prefixes "saddle-<verb>: " and exits with the code. */
#ifndef SADDLE_ERROR_H
#define SADDLE_ERROR_H

/* The values are the stage exit codes of SPEC §8. */
typedef enum {
    SD_OK = 0,
    SD_EFAIL = 1,   /* other failure: I/O, solver, out of memory */
    SD_EUSAGE = 2,  /* bad command line */
    SD_EDATA = 3    /* invalid input data */
} sd_status;

typedef struct {
    sd_status code;
    char msg[1024];
} sd_error;

#if defined(__GNUC__)
#define SD_PRINTF(a, b) __attribute__((format(printf, a, b)))
#else
#define SD_PRINTF(a, b)
#endif

/* Record a failure (if err is not NULL) and return code, so a caller can
 * write `return sd_fail(err, SD_EDATA, "%s: truncated", path);`. */
sd_status sd_fail(sd_error *err, sd_status code, const char *fmt, ...) SD_PRINTF(3, 4);

/* Clear err to SD_OK with an empty message. */
void sd_error_clear(sd_error *err);

#endif
