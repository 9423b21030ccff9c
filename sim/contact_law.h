/* The force laws of one contact element (SPEC §6.1), as small inline
 * functions (they run once per active element in the contact loop):
 * layer stiffness (eq. 3.46), the linear (eq. 3.48) and nonlinear
 * (eq. 3.49-3.50, integrated with its factor 2h) spring laws with the
 * nonlinear law's tangent continuation, and the regularised Coulomb
 * friction of eq. 2.39. Units: mm, N, s. */
#ifndef SADDLE_CONTACT_LAW_H
#define SADDLE_CONTACT_LAW_H

#include <math.h>
#include <stdint.h>
#include <string.h>

/* c = E (1 - nu) / ((1 + nu)(1 - 2 nu) 2h), eq. 3.46 (two equal layers of
 * thickness h; E in N/mm^2 = MPa gives N/mm^3). */
static inline double contact_layer_stiffness(double E, double nu, double h)
{
    return E * (1 - nu) / ((1 + nu) * (1 - 2 * nu) * 2 * h);
}

/* -ln(1 - x) = 2 atanh(z) for z = x / (2 - x) <= 1/7 (x <= 1/4), by the
 * series in w = z^2 (eleven terms: exact to rounding, within 1e-15 of
 * log1p) evaluated by Estrin's scheme, with the coefficients 1/(2k + 1)
 * as constants (multiplications, no division). contact_lanes.h has a
 * copy of this series for several lanes at a time: change both together. */
static inline double contact_neg_log1m_z(double z)
{
    double w = z * z, w2 = w * w, w4 = w2 * w2, w8 = w4 * w4;
    double q0 = 1 + w * (1.0 / 3), q1 = 1.0 / 5 + w * (1.0 / 7), q2 = 1.0 / 9 + w * (1.0 / 11),
           q3 = 1.0 / 13 + w * (1.0 / 15);
    double q4 = 1.0 / 17 + w * (1.0 / 19), q5 = 1.0 / 21;
    double r0 = q0 + q1 * w2, r1 = q2 + q3 * w2, r2 = q4 + q5 * w2;
    return 2 * z * ((r0 + r1 * w4) + r2 * w8);
}

/* Cody and Waite's split of ln 2: LN2_HI has trailing zero bits, so
 * e LN2_HI is exact for the small integers e used here. */
#define CONTACT_LN2_HI 6.93147180369123816490e-01
#define CONTACT_LN2_LO 1.90821492927058770002e-10

/* -ln(1 - x) for 1/4 < x < 1: y = 1 - x (exact above 1/2, one rounding
 * below) as m 2^e with m in (sqrt(1/2), sqrt(2)] taken from its bits,
 * ln m = 2 atanh((m - 1)/(m + 1)) by the series above (|z| < 0.172: exact
 * to rounding), within 1e-15 relative of log1p (the rounding of 1 - x
 * below 1/2 and of the sum). contact_lanes.h does the same
 * operations in lanes: change both together. */
static inline double contact_neg_log1m_big(double x)
{
    double y = 1 - x, m;
    uint64_t b;
    memcpy(&b, &y, sizeof b);
    long long e = (long long)((b >> 52) & 0x7ff) - 1023;
    b = (b & 0x000fffffffffffffULL) | 0x3ff0000000000000ULL;
    memcpy(&m, &b, sizeof m);
    if (m > 1.41421356237309504880) {
        m = m * 0.5;
        e = e + 1;
    }
    double de = (double)e;
    return 0 - (de * CONTACT_LN2_HI + (de * CONTACT_LN2_LO + contact_neg_log1m_z((m - 1) / (m + 1))));
}

/* -ln(1 - x), 0 <= x < 1. */
static inline double contact_neg_log1m(double x)
{
    return x <= 0.25 ? contact_neg_log1m_z(x / (2 - x)) : contact_neg_log1m_big(x);
}

/* Spring force of an element of area A penetrated by u >= 0:
 * linear F = c A u (eq. 3.48); nonlinear F = -2h c A ln(1 - u/2h)
 * (eq. 3.49-3.50), continued on its tangent line beyond u = xt 2h
 * (xt = tangent fraction, 0 < xt < 1), where *tangent is set to 1
 * (else 0). One division on the common path. */
static inline double contact_spring_force(int nonlinear, double c, double h, double xt, double A, double u, int *tangent)
{
    *tangent = 0;
    if (!nonlinear)
        return c * A * u;                                      /* eq. 3.48 */
    double k = 2 * h * c * A;
    if (u <= 0.5 * h && xt >= 0.25)                            /* x = u/2h <= 1/4 */
        return k * contact_neg_log1m_z(u / (4 * h - u));       /* eq. 3.50 with its factor 2h */
    double x = u / (2 * h);
    if (x <= xt)
        return k * contact_neg_log1m(x);
    *tangent = 1;   /* the tangent line at xt: value and slope c A / (1 - xt) continue */
    return k * (contact_neg_log1m(xt) + (x - xt) / (1 - xt));
}

/* Magnitude of the regularised Coulomb friction force (eq. 2.39) for a
 * normal force fn >= 0 and tangential speed vt >= 0:
 * mu fn for vt >= vbar, else mu fn (vt/vbar)(2 - vt/vbar). Continuous
 * with a continuous slope at vbar, 0 at vt = 0. */
static inline double contact_friction_force(double mu, double fn, double vt, double vbar)
{
    if (vt >= vbar)
        return mu * fn;
    double r = vt / vbar;
    return mu * fn * r * (2 - r);
}

#endif
