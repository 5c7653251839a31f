"""C99 source of an exported controller: one self-contained header, double precision or float32.

The generated file (``nanofb export DESIGN --format c``) defines ``nanofb_state`` (a flat array
of ``NANOFB_NX`` reals and the sample counter), ``nanofb_init(&s)`` (returns the command ``u_0``
held before the first sample) and ``nanofb_step(&s, F_m)`` (one sample: the measured force
[nN] in, the command [nm] out). Every operation is written in the order the compiled kernel
performs it (:mod:`nanofb.sim._kcontrol`, ``_kbuiltins``, ``_kestimators``, ``_loop``), so,
compiled without contraction of multiply-adds (``-ffp-contract=off``) and with the same libm, the
double build reproduces the simulator's commands bit for bit. ``#define NANOFB_FLOAT32``
before including it gives a float32 build (float arithmetic and ``sinf``, ``cosf``, ...).
"""

from __future__ import annotations

import math
from typing import Any

from ._document import check_document

__all__ = ["c_source"]


def _lit(v: float) -> str:
    v = float(v)
    if math.isnan(v):
        return "NAN"
    if math.isinf(v):
        return "INFINITY" if v > 0 else "(-INFINITY)"
    return repr(v)


def _const(name: str, v: float) -> str:
    return f"#define {name} NFB_LIT({_lit(v)})"


_HEAD = """\
/* Sampled controller exported by {generator} (schema nanofb.controller v{version}).
 * design: {design}; controller: {controller}; Ts = {Ts} s.
 *
 * Units: input F_m in nN (1 nN = 1e-9 N), the mean measured lateral force over the sample
 * interval (t_(k-1), t_k] (integrate-and-dump); output u in nm (1 nm = 1e-9 m), the stage
 * command held over [t_k, t_(k+1)) (zero-order hold). t_k = k Ts with the sample counter k.
 * Reference x*(t) = v* t with v* = {v_star} nm/s.
 *
 * Use:  nanofb_state s;  double u0 = nanofb_init(&s);   (apply u0 until the first sample)
 *       every Ts:  u = nanofb_step(&s, F_m);               (apply u until the next sample)
 * #define NANOFB_FLOAT32 before including this file for the float32 variant.
 * Reproduces nanofb's simulator bit for bit in double precision when compiled with
 * -ffp-contract=off (no fused multiply-add) against the same libm (docs/export.md).
 */
#ifndef NANOFB_CONTROLLER_H
#define NANOFB_CONTROLLER_H

#include <math.h>

#ifdef NANOFB_FLOAT32
typedef float nanofb_real;
#define NFB_LIT(x) ((float)(x))
#define NFB_SIN sinf
#define NFB_COS cosf
#define NFB_FABS fabsf
#define NFB_FLOOR floorf
#define NFB_RTOL NFB_LIT(4.8e-7)
#define NFB_TINY NFB_LIT(1e-30)
#else
typedef double nanofb_real;
#define NFB_LIT(x) (x)
#define NFB_SIN sin
#define NFB_COS cos
#define NFB_FABS fabs
#define NFB_FLOOR floor
#define NFB_RTOL 1e-15
#define NFB_TINY 1e-300
#endif

#define NFB_PI NFB_LIT(3.141592653589793)
/* state slots */
#define NANOFB_U_PREV 0 /* command held over the interval just ended [nm] */
#define NANOFB_Q 1      /* integral of e = xhat - x* [nm s] (trapezoidal) */
#define NANOFB_EPREV 2  /* last e [nm] */
#define NANOFB_XHAT 3   /* last position estimate [nm] */
{slots}

typedef struct {{
    long k;                     /* samples taken */
    nanofb_real x[NANOFB_NX];   /* the state, slots above */
}} nanofb_state;

/* law: Real-time feedback control with nominal parameters */
{law_consts}

static inline nanofb_real nanofb_law_u(nanofb_real t, nanofb_real xhat, nanofb_real e, nanofb_real q)
{{
    nanofb_real lattice = NFB_F_FF * NFB_SIN(NFB_LIT(2.0) * NFB_PI * xhat / NFB_A);
    return NFB_VS * t + (NFB_FMEAN + lattice - NFB_KX * e - NFB_KI * q) / NFB_KC;
}}

static inline nanofb_real nanofb_law_start(nanofb_state *s, nanofb_real xhat0)
{{
    s->x[NANOFB_Q] = NFB_LIT(0.0);
    s->x[NANOFB_EPREV] = xhat0;
    return nanofb_law_u(NFB_LIT(0.0), xhat0, xhat0, NFB_LIT(0.0));
}}

static inline nanofb_real nanofb_law(nanofb_state *s, nanofb_real t, nanofb_real xhat)
{{
    nanofb_real e = xhat - NFB_VS * t;
    nanofb_real q = s->x[NANOFB_Q] + NFB_LIT(0.5) * NFB_TS * (s->x[NANOFB_EPREV] + e);
    s->x[NANOFB_Q] = q;
    s->x[NANOFB_EPREV] = e;
    return nanofb_law_u(t, xhat, e, q);
}}
"""

_WINDOW = """\
/* window filter: N taps, r = exp(-gamma_ft Ts), gain = Ts c / T */
{consts}
static const nanofb_real NFB_POW[{N}] = {
{powers}
};

static inline nanofb_real nanofb_window_init(nanofb_state *s, nanofb_real xhat0)
{
    nanofb_real u0 = nanofb_law_start(s, xhat0);
    nanofb_real f0 = NFB_KC * (u0 - xhat0);
    for (long i = 0; i < NFB_N; ++i)
        s->x[NANOFB_BUF + i] = f0;
    s->x[NANOFB_S] = f0 * NFB_PSUM;
    s->x[NANOFB_XHAT] = xhat0;
    return u0;
}

static inline nanofb_real nanofb_window(nanofb_state *s, long k, nanofb_real F_m)
{
    long i = k % NFB_N;
    nanofb_real old = s->x[NANOFB_BUF + i];
    nanofb_real S;
    s->x[NANOFB_BUF + i] = F_m;
    if (i == 0) { /* exact re-summation, newest first */
        S = NFB_LIT(0.0);
        for (long j = 0; j < NFB_N; ++j) {
            long m = i >= j ? i - j : i - j + NFB_N;
            S = S + NFB_POW[j] * s->x[NANOFB_BUF + m];
        }
    } else {
        S = NFB_R * s->x[NANOFB_S] + F_m - NFB_RN * old;
    }
    s->x[NANOFB_S] = S;
    return NFB_GAIN * S;
}
"""

_ROOT = """\
/* the estimator/law loop K y - F_ff sin(b y) = rhs: the root nearest the previous estimate
   (a port of nanofb.sim._loop.nearest_root, operation for operation) */
{consts}

static inline nanofb_real nanofb_g(nanofb_real y, nanofb_real r)
{{
    return NFB_K * y - NFB_F_FF * NFB_SIN(NFB_RB * y) - r;
}}

static inline nanofb_real nanofb_newton(nanofb_real lo, nanofb_real glo, nanofb_real hi, nanofb_real y,
                                 nanofb_real gy, nanofb_real r)
{{
    const nanofb_real half_curv = NFB_LIT(0.5) * NFB_F_FF * NFB_RB * NFB_RB;
    for (int it = 0; it < 200; ++it) {{
        nanofb_real dg, yn, d, tol;
        int newton;
        if (gy == NFB_LIT(0.0))
            return y;
        if ((gy > NFB_LIT(0.0)) == (glo > NFB_LIT(0.0))) {{
            lo = y;
            glo = gy;
        }} else {{
            hi = y;
        }}
        dg = NFB_K - NFB_F_FF * NFB_RB * NFB_COS(NFB_RB * y);
        yn = dg != NFB_LIT(0.0) ? y - gy / dg : NFB_LIT(0.5) * (lo + hi);
        newton = lo < yn && yn < hi;
        if (!newton)
            yn = NFB_LIT(0.5) * (lo + hi);
        d = yn - y;
        tol = NFB_RTOL * (NFB_FABS(y) + NFB_TINY);
        if (NFB_FABS(d) <= tol || (newton && d * d * half_curv <= tol * NFB_FABS(dg))
            || hi - lo <= NFB_LIT(0.4) * tol)
            return yn;
        y = yn;
        gy = nanofb_g(y, r);
    }}
    return y;
}}

static inline nanofb_real nanofb_own_piece(nanofb_real yp, nanofb_real lo, nanofb_real hi, int increasing,
                                    nanofb_real r)
{{
    nanofb_real gp = nanofb_g(yp, r), ge;
    if (gp == NFB_LIT(0.0))
        return yp;
    if ((gp > NFB_LIT(0.0)) == (increasing != 0)) {{ /* the root is left of yp */
        ge = nanofb_g(lo, r);
        if (ge == NFB_LIT(0.0))
            return lo;
        return (ge > NFB_LIT(0.0)) != (gp > NFB_LIT(0.0)) ? nanofb_newton(lo, ge, yp, yp, gp, r) : NAN;
    }}
    ge = nanofb_g(hi, r);
    if (ge == NFB_LIT(0.0))
        return hi;
    return (ge > NFB_LIT(0.0)) != (gp > NFB_LIT(0.0)) ? nanofb_newton(yp, gp, hi, yp, gp, r) : NAN;
}}

static inline nanofb_real nanofb_edge(long m)
{{
    long j = m >= 0 ? m / 2 : -((1 - m) / 2); /* floor(m / 2) */
    return (nanofb_real)j * NFB_A + (m - 2 * j == 1 ? NFB_RY1 : -NFB_RY1);
}}

static inline nanofb_real nanofb_nearest_root(nanofb_real r, nanofb_real yprev)
{{
    nanofb_real lo_all, hi_all, yp, t, best, bestd;
    long j, m0;
    if (!isfinite(r))
        return NAN;
    lo_all = (r - NFB_F_FF) / NFB_K;
    hi_all = (r + NFB_F_FF) / NFB_K;
    t = lo_all > yprev ? lo_all : yprev;
    yp = hi_all < t ? hi_all : t;
    if (NFB_RY1 < NFB_LIT(0.0)) {{ /* monotone: one root */
        nanofb_real lo = lo_all - NFB_LIT(1e-12), hi = hi_all + NFB_LIT(1e-12), y, mid;
        y = nanofb_own_piece(yp, lo, hi, 1, r);
        if (isfinite(y))
            return y;
        mid = NFB_LIT(0.5) * (lo + hi);
        return nanofb_newton(lo, nanofb_g(lo, r), hi, mid, nanofb_g(mid, r), r);
    }}
    j = (long)NFB_FLOOR((yp + NFB_RY1) / NFB_A);
    m0 = yp < (nanofb_real)j * NFB_A + NFB_RY1 ? 2 * j : 2 * j + 1;
    best = nanofb_own_piece(yp, nanofb_edge(m0), nanofb_edge(m0 + 1), m0 % 2 != 0, r);
    bestd = isfinite(best) ? NFB_FABS(best - yp) : INFINITY;
    if (!isfinite(best))
        best = yp;
    for (long ring = 1; ring < 1000000; ++ring) {{
        int inside = 0;
        if ((nanofb_real)(ring - 1) * NFB_RLMIN > bestd)
            break;
        for (int side = 0; side < 2; ++side) {{
            long m = side == 0 ? m0 - ring : m0 + ring;
            nanofb_real lo = nanofb_edge(m), hi = nanofb_edge(m + 1), dist, glo, ghi;
            if (hi < lo_all || lo > hi_all)
                continue;
            inside = 1;
            dist = yp < lo ? lo - yp : (yp > hi ? yp - hi : NFB_LIT(0.0));
            if (dist >= bestd)
                continue; /* this piece cannot hold a nearer root */
            glo = nanofb_g(lo, r);
            ghi = nanofb_g(hi, r);
            if ((glo <= NFB_LIT(0.0)) != (ghi <= NFB_LIT(0.0)) || glo == NFB_LIT(0.0)) {{
                nanofb_real mid = NFB_LIT(0.5) * (lo + hi);
                nanofb_real y = nanofb_newton(lo, glo, hi, mid, nanofb_g(mid, r), r);
                if (NFB_FABS(y - yp) < bestd) {{
                    best = y;
                    bestd = NFB_FABS(y - yp);
                }}
            }}
        }}
        if (!inside && bestd < INFINITY)
            break;
    }}
    return best;
}}
"""

_PAPER_STEP = """\
static inline nanofb_real nanofb_init_at(nanofb_state *s, nanofb_real xhat0)
{{
    nanofb_real u0;
    for (int i = 0; i < NANOFB_NX; ++i)
        s->x[i] = NFB_LIT(0.0);
    s->k = 0;
    u0 = nanofb_window_init(s, xhat0);
    s->x[NANOFB_U_PREV] = u0;
    return u0;
}}

/* one sample: F_m [nN] of the interval just ended -> the command [nm] to hold until the next */
static inline nanofb_real nanofb_step(nanofb_state *s, nanofb_real F_m)
{{
    nanofb_real t, Fhat, xhat, u;
    s->k += 1;
    t = (nanofb_real)s->k * NFB_TS;
    Fhat = nanofb_window(s, s->k, F_m);
{estimate}
    s->x[NANOFB_XHAT] = xhat;
    u = nanofb_law(s, t, xhat);
    s->x[NANOFB_U_PREV] = u;
    return u;
}}
"""

_DIRECT = """\
/* direct: xhat = u_prev - F_m / k_c, low-passed about the reference when beta > 0 */
{consts}

static inline nanofb_real nanofb_init_at(nanofb_state *s, nanofb_real xhat0)
{{
    nanofb_real u0;
    for (int i = 0; i < NANOFB_NX; ++i)
        s->x[i] = NFB_LIT(0.0);
    s->k = 0;
    s->x[NANOFB_D] = xhat0;
    s->x[NANOFB_XHAT] = xhat0;
    u0 = nanofb_law_start(s, xhat0);
    s->x[NANOFB_U_PREV] = u0;
    return u0;
}}

static inline nanofb_real nanofb_step(nanofb_state *s, nanofb_real F_m)
{{
    nanofb_real t, y, xs, xhat, u;
    s->k += 1;
    t = (nanofb_real)s->k * NFB_TS;
    y = s->x[NANOFB_U_PREV] - F_m / NFB_D_KC;
    xs = NFB_D_VS * t;
    if (NFB_BETA == NFB_LIT(0.0)) {{
        s->x[NANOFB_D] = y - xs;
        xhat = y;
    }} else {{
        nanofb_real d = NFB_BETA * s->x[NANOFB_D] + (NFB_LIT(1.0) - NFB_BETA) * (y - xs);
        s->x[NANOFB_D] = d;
        xhat = xs + d;
    }}
    s->x[NANOFB_XHAT] = xhat;
    u = nanofb_law(s, t, xhat);
    s->x[NANOFB_U_PREV] = u;
    return u;
}}
"""

_KALMAN = """\
/* kalman: steady-state filter of the sampled tip, lattice force as a known input at the estimate */
{consts}
static const nanofb_real NFB_PHI[{n}][{n}] = {{
{phi}
}};
static const nanofb_real NFB_GAMMA[{n}] = {{{gamma}}};
static const nanofb_real NFB_RAMP[{n}] = {{{ramp}}};
static const nanofb_real NFB_L[{n}] = {{{gain}}};

static inline nanofb_real nanofb_init_at(nanofb_state *s, nanofb_real xhat0)
{{
    nanofb_real u0;
    for (int i = 0; i < NANOFB_NX; ++i)
        s->x[i] = NFB_LIT(0.0);
    s->k = 0;
    s->x[NANOFB_Z] = xhat0;
    s->x[NANOFB_XHAT] = xhat0;
    u0 = nanofb_law_start(s, xhat0);
    s->x[NANOFB_U_PREV] = u0;
    return u0;
}}

static inline nanofb_real nanofb_step(nanofb_state *s, nanofb_real F_m)
{{
    nanofb_real t, y, vT, xs, xs_prev, ph, sn, cs, f0, f1, innov, xhat, u;
    nanofb_real zp[NFB_NZ];
    nanofb_real u_prev = s->x[NANOFB_U_PREV];
    s->k += 1;
    t = (nanofb_real)s->k * NFB_TS;
    y = u_prev - F_m / NFB_K_KC;
    vT = NFB_K_VS * NFB_K_TS;
    xs = NFB_K_VS * t;
    xs_prev = xs - vT;
    ph = (NFB_LIT(2.0) * NFB_PI / NFB_K_A) * (xs_prev + s->x[NANOFB_Z]);
    sn = NFB_SIN(ph);
    cs = NFB_COS(ph);
    f0 = NFB_K_KC * (u_prev - xs_prev) - NFB_K_FMEAN - NFB_K_F2 * sn;
    f1 = -(NFB_K_KC + (NFB_LIT(2.0) * NFB_PI / NFB_K_A) * NFB_K_F2 * cs) * NFB_K_VS;
    for (int i = 0; i < NFB_NZ; ++i) {{
        nanofb_real pz = NFB_PHI[i][0] * s->x[NANOFB_Z];
        for (int j = 1; j < NFB_NZ; ++j)
            pz = pz + NFB_PHI[i][j] * s->x[NANOFB_Z + j];
        zp[i] = pz + NFB_GAMMA[i] * f0 + NFB_RAMP[i] * f1;
    }}
    innov = (y - xs + NFB_LIT(0.5) * vT) - zp[2] / NFB_K_TS;
    for (int i = 0; i < NFB_NZ; ++i)
        s->x[NANOFB_Z + i] = zp[i] + NFB_L[i] * innov;
    xhat = xs + s->x[NANOFB_Z];
    s->x[NANOFB_XHAT] = xhat;
    u = nanofb_law(s, t, xhat);
    s->x[NANOFB_U_PREV] = u;
    return u;
}}
"""

_TAIL = """\
/* initial estimate of the design [nm] (x0 + dxhat0) */
#define NANOFB_XHAT0 NFB_LIT({xhat0})

/* start: state from the design's initial estimate; returns u_0 [nm] */
static inline nanofb_real nanofb_init(nanofb_state *s)
{{
    return nanofb_init_at(s, NANOFB_XHAT0);
}}

#endif /* NANOFB_CONTROLLER_H */
"""


def _list(values, per_line: int = 4, indent: str = "    ") -> str:
    items = [f"NFB_LIT({_lit(v)})" for v in values]
    lines = [indent + ", ".join(items[i:i + per_line]) for i in range(0, len(items), per_line)]
    return ",\n".join(lines)


def c_source(doc: dict[str, Any]) -> str:
    """The C99 header of an exported controller document (:func:`~nanofb.export.controller_document`).

    Parameters
    ----------
    doc : dict
        A ``nanofb.controller`` document, schema version 1.

    Returns
    -------
    str
        A self-contained header (``#include`` it in one translation unit); see the module docstring.
    """
    doc = check_document(doc)
    law, est, base = doc["law"], doc["estimator_parameters"], doc["estimator"]
    law_consts = "\n".join(_const(n, law[k]) for n, k in (
        ("NFB_KC", "k_c"), ("NFB_KX", "k_x"), ("NFB_KI", "k_I"), ("NFB_FMEAN", "F_mean"),
        ("NFB_F_FF", "F_ff"), ("NFB_A", "a"), ("NFB_VS", "v_star"), ("NFB_TS", "Ts"), ("NFB_K", "K")))
    if base in ("paper", "paper-zoh"):
        N = int(est["N"])
        slots = (f"#define NANOFB_S 4       /* window sum */\n"
                 f"#define NANOFB_BUF 5     /* ring buffer of the last N = {N} measurements [nN] */\n"
                 f"#define NANOFB_NX {5 + N}")
    elif base == "direct":
        slots = "#define NANOFB_D 4       /* filter state d = xhat - x* [nm] */\n#define NANOFB_NX 5"
    else:
        n = int(est["n"])
        slots = f"#define NANOFB_Z 4       /* filter state (e, w, s[, d]) */\n#define NANOFB_NX {4 + n}"
    parts = [_HEAD.format(generator=doc["generator"], version=doc["schema_version"], design=doc["design"],
                          controller=doc["controller"], Ts=_lit(doc["sample_period"]["value"]),
                          v_star=_lit(doc["reference"]["v_star"]), slots=slots, law_consts=law_consts)]
    if base in ("paper", "paper-zoh"):
        consts = "\n".join([f"#define NFB_N {int(est['N'])}L"] + [_const(n, est[k]) for n, k in (
            ("NFB_R", "r"), ("NFB_RN", "rN"), ("NFB_GAIN", "gain"), ("NFB_PSUM", "power_sum"))])
        parts.append(_WINDOW.replace("{consts}", consts).replace("{N}", str(int(est["N"])))
                     .replace("{powers}", _list(est["powers"])))
        if base == "paper":
            rc = "\n".join(_const(n, est[k]) for n, k in (("NFB_RB", "root_b"), ("NFB_RY1", "root_y1"),
                                                          ("NFB_RLMIN", "root_lmin")))
            parts.append(_ROOT.format(consts=rc))
            estimate = ("    xhat = nanofb_nearest_root(NFB_K * NFB_VS * t + NFB_FMEAN\n"
                        "                               - NFB_KI * (s->x[NANOFB_Q] + NFB_LIT(0.5) * NFB_TS"
                        " * s->x[NANOFB_EPREV]) - Fhat,\n"
                        "                               s->x[NANOFB_XHAT]);")
        else:
            estimate = "    xhat = s->x[NANOFB_U_PREV] - Fhat / NFB_KC;"
        parts.append(_PAPER_STEP.format(estimate=estimate))
    elif base == "direct":
        consts = "\n".join(_const(n, est[k]) for n, k in (("NFB_BETA", "beta"), ("NFB_D_KC", "k_c"),
                                                          ("NFB_D_VS", "v_star")))
        parts.append(_DIRECT.format(consts=consts))
    else:
        n = int(est["n"])
        consts = "\n".join([f"#define NFB_NZ {n}"] + [_const(nm, est[k]) for nm, k in (
            ("NFB_K_KC", "k_c"), ("NFB_K_FMEAN", "F_mean"), ("NFB_K_F2", "F_f2"), ("NFB_K_A", "a"),
            ("NFB_K_VS", "v_star"), ("NFB_K_TS", "Ts"))])
        phi = ",\n".join("    {" + ", ".join(f"NFB_LIT({_lit(v)})" for v in row) + "}" for row in est["Phi"])
        parts.append(_KALMAN.format(consts=consts, n=n, phi=phi,
                                    gamma=", ".join(f"NFB_LIT({_lit(v)})" for v in est["Gamma"]),
                                    ramp=", ".join(f"NFB_LIT({_lit(v)})" for v in est["Ramp"]),
                                    gain=", ".join(f"NFB_LIT({_lit(v)})" for v in est["L"])))
    parts.append(_TAIL.format(xhat0=_lit(doc["initial"]["xhat0"])))
    return "\n".join(parts)
