/* Minimal assertion helpers for the C tests: each check prints what it
 * compared, failures are counted, and check_done() gives the exit code. */
#ifndef SADDLE_TEST_CHECK_H
#define SADDLE_TEST_CHECK_H

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

static int check_failures_;
static int check_count_;

#define CHECK(cond)                                                                 \
    do {                                                                            \
        check_count_++;                                                             \
        if (!(cond)) {                                                              \
            check_failures_++;                                                      \
            fprintf(stderr, "%s:%d: FAILED: %s\n", __FILE__, __LINE__, #cond);      \
        }                                                                           \
    } while (0)

/* |got - want| <= tol */
#define CHECK_NEAR(got, want, tol)                                                  \
    do {                                                                            \
        double g_ = (got), w_ = (want), t_ = (tol);                                 \
        check_count_++;                                                             \
        if (!(fabs(g_ - w_) <= t_)) {                                               \
            check_failures_++;                                                      \
            fprintf(stderr, "%s:%d: FAILED: %s = %.17g, want %.17g +- %.3g\n",      \
                    __FILE__, __LINE__, #got, g_, w_, t_);                          \
        }                                                                           \
    } while (0)

static inline int check_done(const char *name)
{
    printf("%s: %d checks, %d failed\n", name, check_count_, check_failures_);
    return check_failures_ ? 1 : 0;
}

#endif
