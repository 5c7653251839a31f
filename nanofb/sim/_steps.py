"""One-step maps of the plant for every (model, scheme): compiled, scalar, side-effect free.

Each step function receives the state ``(x, v)`` at time ``t``, the step
``h``, the Brownian increment ``dW`` of the step and the held control
``u_mid`` (the control at the step midpoint), and returns

    (dx, dv, rxx, rxv, rvv, refine, fail, frozen)

The new state is ``x + dx + rxx a0 + rxv a1``, ``v + dv + rvv a1`` with two
fresh standard normals ``a0, a1`` that are independent of ``dW`` (the part of
the exact Gaussian step that ``dW`` does not determine). ``dx, dv`` depend
on the noise only through ``dW``, so ``refine`` (the step-size criterion
evaluated on them) never looks at ``a0, a1``: refining or not cannot bias
their distribution.

Parameters arrive in ``fp`` (indices ``FP_*``): the float64 array of ``simulate``, or inside the
kernel the same values as a tuple (:func:`fp_tuple`), which a call passes without the atomic
reference-count updates an array argument costs.
"""

from __future__ import annotations

import math

from ._friction import (
    LINEAR,
    PAPER,
    SMOOTH,
    bridge_mean_log_coulomb,
    fric,
    fric_inv,
    fric_path_mean_vr,
    fric_vr,
    path_mean_vr,
    smooth_vr,
)
from ._jit import njit
from ._noise_average import N_AVG, velocity_moments
from ._ou2 import MU_MAX, ou2_coeffs_im, phi1_real

# float parameter slots
FP_KC, FP_M, FP_F0, FP_F1, FP_F2, FP_V1, FP_A, FP_DPHI, FP_SIG, FP_VS = range(10)
FP_TOLX, FP_TOLV, FP_VFLOOR, FP_VMAX, FP_XMAX, FP_SIGETA, FP_DT, FP_STIFF, FP_NOISELIN = range(10, 19)
FP_NSIG, FP_LATNOISE, FP_SECANT = 19, 20, 21
# FP_AVG: separation tolerance of the noise-averaged stiff step (0 disables it; see _averaged);
# FP_TAUV: the velocity's correlation time at the operating point (steps below stiff * FP_TAUV
# are not averaged); FP_SHIFT: 1 adds the noise-induced mean-velocity shift to slaved steps
FP_AVG, FP_TAUV, FP_SHIFT = 22, 23, 24
N_FP = 25
# derived constants appended by fp_tuple (kernel only): v_r of fric and of fric_path_mean, F_f2 2 pi/a,
# 1/m, 2 pi/a, sigma/m (reciprocals multiply where the plain array divides)
FP_VR, FP_VRPM, FP_LK, FP_INVM, FP_KA, FP_SM = 25, 26, 27, 28, 29, 30
# failure codes
OK, FAIL_VNONPOS, FAIL_NONFINITE, FAIL_DIVERGED, FAIL_NEWTON = 0, 1, 2, 3, 4
TWO_PI = 2.0 * math.pi
_INV_PI = 1.0 / math.pi
#: Velocity spreads ``D_xi/(2 m (|F(V)| + F_f1))`` (the Coulomb-like width of the law ``p(v | F)``)
#: within which a non-stiff step's velocity counts as thermalized and may be averaged.
THERMAL_SPREADS = 8.0
# friction chord of the non-stiff exponential step (see step_inertial_exp)
FMEAN_TRAPEZOID, FMEAN_PATH, FMEAN_BRIDGE = 1, 2, 3


@njit(cache=True, error_model="numpy")
def fp_tuple(fp):
    """The parameter array ``fp`` as a tuple (same ``FP_*`` indices) plus the derived constants.

    ``FP_VR``, ``FP_VRPM``: ``v_r`` exactly as :func:`fric` and :func:`fric_path_mean`
    compute it; ``FP_LK``: ``F_f2 2 pi / a`` as :func:`_lattice` computes it; ``FP_INVM``,
    ``FP_KA``, ``FP_SM``: ``1/m``, ``2 pi/a``, ``sigma/m``, so that the step multiplies where
    it divided (issue 10 C: equal to rounding, not bit for bit). Step functions use them;
    functions also called with the plain array do not.
    """
    F0, F1, v1 = fp[FP_F0], fp[FP_F1], fp[FP_V1]
    return (fp[0], fp[1], fp[2], fp[3], fp[4], fp[5], fp[6], fp[7], fp[8], fp[9], fp[10], fp[11],
            fp[12], fp[13], fp[14], fp[15], fp[16], fp[17], fp[18], fp[19], fp[20], fp[21], fp[22],
            fp[23], fp[24], smooth_vr(F0, F1, v1), path_mean_vr(v1, F0 / F1), fp[FP_F2] * TWO_PI / fp[FP_A],
            1.0 / fp[FP_M], TWO_PI / fp[FP_A], fp[FP_SIG] / fp[FP_M])


@njit(cache=True, error_model="numpy")
def _lattice(x, fp):
    th = TWO_PI * x / fp[FP_A] + fp[FP_DPHI]
    F2 = fp[FP_F2]
    return F2 * math.sin(th), F2 * TWO_PI / fp[FP_A] * math.cos(th)


@njit(cache=True, error_model="numpy")
def _lattice_kc(x, fp):
    """:func:`_lattice` on the kernel's tuple (``F_f2 2 pi/a`` and ``2 pi/a`` precomputed) and
    ``cos(2 pi x/a + Dphi)``, from one ``sincos`` (a long step reuses the cos)."""
    th = x * fp[FP_KA] + fp[FP_DPHI]
    c = math.cos(th)
    return fp[FP_F2] * math.sin(th), fp[FP_LK] * c, c


@njit(cache=True, error_model="numpy")
def _lattice_force(x, fp):
    """The lattice force of :func:`_lattice_kc` alone (no slope: one ``sin``; the kernel's tuple)."""
    return fp[FP_F2] * math.sin(x * fp[FP_KA] + fp[FP_DPHI])


@njit(cache=True, error_model="numpy")
def _criteria(v, dx, dv, vref, qx, qv, h, fp):
    """Step-size test on the prediction from ``dW`` alone; True means refine.

    Velocity: the change away from the friction linearization point may not
    exceed ``tol_v (|v_ref| + v_floor)`` plus ``n_sigma`` noise widths of the
    velocity over the step (``|qv| sqrt(h)``), so that steps dominated by the
    noise are not refined for resolving what the noise blurs anyway.
    Lattice: ``|dx| <= tol_x a`` unless the lattice impulse over the step,
    ``F_f2 sqrt(h)``, is below ``lat_noise`` times the noise impulse
    ``sigma`` (in units of ``sqrt(h)``).
    """
    ns = fp[FP_NSIG] * math.sqrt(h)
    if abs(v + dv - vref) > fp[FP_TOLV] * (abs(vref) + fp[FP_VFLOOR]) + ns * abs(qv):
        return True
    F2 = fp[FP_F2]
    if F2 > 0.0 and F2 * math.sqrt(h) > fp[FP_LATNOISE] * fp[FP_SIG]:
        if abs(dx) > fp[FP_TOLX] * fp[FP_A] + ns * abs(qx):
            return True
    return False


@njit(cache=True, error_model="numpy")
def _lin_step(h, K, cr, im, bx, bv, sm):
    """Mean (incl. the dW coefficients) and residual factors of the linearized step (``im = 1/m``)."""
    al, be, w, jxx, jvv, mu = ou2_coeffs_im(h, K, cr, im)
    if mu > MU_MAX:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, False
    s = -0.5 * h * cr * im
    dxm = h * (al * bx + be * (-s * bx + h * bv))
    dvm = h * (al * bv + be * (-(h * K * im) * bx + s * bv))
    qx = sm * be * h
    qv = sm * w
    # residual covariance / ((sigma/m)^2 h), x scaled by 1/h
    rxx_ = jxx - be * be
    rxv_ = 0.5 * w * w - be * w
    rvv_ = jvv - w * w
    sh = sm * math.sqrt(h)
    lxx, lxv, lvv = 0.0, 0.0, 0.0
    if rvv_ > 1e-300:
        lvv = math.sqrt(rvv_)
        lxv = rxv_ / lvv
        if rxx_ > 0.0:
            lim = math.sqrt(rxx_)
            lxv = max(-lim, min(lim, lxv))
            lxx = math.sqrt(max(rxx_ - lxv * lxv, 0.0))
        else:
            lxv = 0.0
    elif rxx_ > 0.0:
        lxx = math.sqrt(rxx_)
    return dxm, dvm, qx, qv, sh * h * lxx, sh * h * lxv, sh * lvv, True


@njit(cache=True, error_model="numpy")
def _slaved_ok(code, Vs, cs, c2s, sig, m, vfl, vr, fp):
    """Whether friction linearized at the slaved velocity ``Vs`` holds across the velocity noise.

    Returns ``(ok, shift)``. The stationary velocity spread of the linearized step is
    ``var = D_xi/(2 m F')``; its skew through the friction curvature moves the mean velocity by
    ``shift = -var F''/(2 F')`` (second order in the spread). ``ok`` with that shift when the spread
    is below ``noise_lin`` times the scale over which the slope changes (``sqrt(V^2 + v_r^2)``
    for ``smooth``, ``V`` for ``paper``); ``ok`` without it when the shift is below the velocity
    tolerance ``tol_v (|V| + v_floor)`` (a slow, nearly stuck tip); never needed for ``linear``.
    """
    if code == LINEAR:
        return True, 0.0
    var = sig * sig / (2.0 * m * cs)
    shift = -var * c2s / (2.0 * cs)
    ell = math.sqrt(Vs * Vs + vr * vr) if code == SMOOTH else abs(Vs)
    lim = fp[FP_NOISELIN] * ell
    if var <= lim * lim:
        return True, shift * fp[FP_SHIFT]
    if abs(shift) <= fp[FP_TOLV] * (abs(Vs) + vfl):
        return True, 0.0
    return False, 0.0


@njit(cache=True, error_model="numpy")
def _averaged(x, v, h, dW, Fext, lk, fp):
    """Noise-averaged stiff step (smooth law): the velocity relaxes to its law ``p(v | F_ext)``.

    The position takes the exponential Euler step of the averaged SDE
    ``dx = (mu + K corr) dt + sqrt(D_x) dW`` linearized in ``x`` (``d mu/dx = -K mu'``,
    ``K = k_c + lattice curvature``; :mod:`._noise_average`); the lattice is frozen as in
    :func:`step_overdamped_exp` for excursions beyond ``a/pi``. The new velocity is a draw of
    the law's mean and spread at the step end (``mu - K mu' dx``, ``sqrt(Var)``).
    Refined when the velocity does not relax within a small fraction of the position's
    relaxation time, ``tau_v mu' |K| > FP_AVG`` (``tau_v = D_x/(2 Var)``), when the lattice froze
    although it is not negligible against the noise, or by :func:`_criteria`.
    """
    kc, m, F2, a, sig = fp[FP_KC], fp[FP_M], fp[FP_F2], fp[FP_A], fp[FP_SIG]
    beta = 2.0 * m / (sig * sig)
    mu, var, Dx, corr = velocity_moments(Fext, beta, m, fp[FP_F0], fp[FP_F1], fp[FP_V1], fp[FP_VR], N_AVG)
    mob = beta * var
    sc = math.sqrt(max(Dx, 0.0))
    K = kc + lk
    # tau_v mu' |K| > separation, tau_v = D_x / (2 Var)
    refine = Dx * mob * abs(K) > 2.0 * var * fp[FP_AVG]
    frozen = False
    z = -h * K * mob
    if z <= MU_MAX:
        p1 = phi1_real(z)
        r = math.sqrt(h * max(phi1_real(2.0 * z) - p1 * p1, 0.0)) * sc
    # the linearized lattice holds within a/pi, the residual spread included (it grows as
    # exp(z) where the lattice curvature makes K < 0)
    if z > MU_MAX or abs(h * (mu + K * corr) * p1 + sc * p1 * dW) + fp[FP_NSIG] * r > a / math.pi:
        frozen = F2 > 0.0
        K = kc
        z = -h * K * mob
        p1 = phi1_real(z)
        r = math.sqrt(h * max(phi1_real(2.0 * z) - p1 * p1, 0.0)) * sc
    b = mu + K * corr
    dx = h * p1 * b + sc * p1 * dW
    if frozen and abs(dx) > 1e-9 * a:
        # the lattice force at x replaced by its average along the predicted path, to first order
        # in mu (a tip that crosses wells within the step feels their mean, not the force at x)
        th = TWO_PI * x / a + fp[FP_DPHI]
        kdx = TWO_PI * dx / a
        Lav = F2 * (math.cos(th) - math.cos(th + kdx)) / kdx
        b += mob * (_lattice_force(x, fp) - Lav)
        dx = h * p1 * b + sc * p1 * dW
    dmu = -K * mob * dx
    if _criteria(mu, dx, dmu, mu, sc * p1, K * mob * sc * p1, h, fp):
        refine = True
    # a frozen lattice is an average over the excursion: only where the lattice impulse is
    # negligible against the noise (the lat_noise test of _criteria in the averaged units:
    # noise force sqrt(D_x)/mu'); otherwise the step must not jump across lattice wells
    if frozen and F2 * mob * math.sqrt(h) > fp[FP_LATNOISE] * sc:
        refine = True
    return dx, mu + dmu - v, r, 0.0, math.sqrt(max(var, 0.0)), refine, OK, frozen


@njit(cache=True, error_model="numpy")
def step_inertial_exp(x, v, t, h, dW, u_mid, code, fp, fmode):
    """Exponential (local-linearization) step of the inertial model.

    Stiff steps (``h F'(v)/m > stiff``) linearize friction at the slaved
    velocity ``V(F_ext)`` (tangent) and the lattice force at ``x``. Other
    steps linearize along a cheap prediction of the step (semi-implicit Euler
    for ``v`` with the same ``dW``): friction by its chord between ``v`` and the
    predicted velocity (a sign change inside the step is then felt), the
    lattice force by its chord, or, for excursions beyond ``a/pi``, by its
    average along the predicted path ``-(U(x + dx) - U(x))/dx``
    (``secant = False``: tangents at the step start).

    ``fmode`` sets the constant part of the friction chord: ``FMEAN_TRAPEZOID``
    (``F(v)``: the mean along the predicted path is ``(F(v) + F(v_p))/2``),
    ``FMEAN_PATH`` (the exact mean of ``F`` along the straight path from ``v`` to
    ``v_p``, from the antiderivative), ``FMEAN_BRIDGE`` (the mean over the
    Brownian bridge of the velocity between ``v`` and ``v_p``, spread
    ``sigma sqrt(h)/m``; smooth law only, otherwise ``FMEAN_PATH``).
    """
    kc, m, F1, F2, a = fp[FP_KC], fp[FP_M], fp[FP_F1], fp[FP_F2], fp[FP_A]
    F0, v1, vs, sig = fp[FP_F0], fp[FP_V1], fp[FP_VS], fp[FP_SIG]
    vfl, vr = fp[FP_VFLOOR], fp[FP_VR]
    L, lk, cth = _lattice_kc(x, fp)
    Fext = kc * (u_mid - x) - L  # spring and lattice force at x
    Fv, cv, c2v = fric_vr(code, v, F0, F1, v1, vs, vr)
    stiff = h * cv * fp[FP_INVM] > fp[FP_STIFF]
    # noise-averaged steps (smooth law): also when the step is long against the Coulomb-like
    # deceleration time m |v| / |F(v)| of a noise-driven velocity, which the slope F' underrates
    avg = fp[FP_AVG] > 0.0 and code == SMOOTH and sig > 0.0 and h > fp[FP_STIFF] * fp[FP_TAUV]
    if stiff or (avg and h * abs(Fv) > fp[FP_STIFF] * m * abs(v)):
        Vs = fric_inv(code, Fext, F0, F1, v1, vs)
        Fs, cs, c2s = fric_vr(code, Vs, F0, F1, v1, vs, vr)
        ok, shift = _slaved_ok(code, Vs, cs, c2s, sig, m, vfl, vr, fp)
        if ok and stiff:
            return _finish(x, v, h, dW, Vs + shift, Fext - Fs - cs * (v - Vs - shift), kc + lk, cs, False,
                           code, fp)
        # a non-stiff step is averaged only for a thermalized velocity: a deterministic transient
        # (the ring-down after a slip) is far outside the law and must be integrated, not replaced
        if not ok and avg and (stiff or abs(v - Vs) <= THERMAL_SPREADS * sig * sig / (
                2.0 * m * (abs(Fs) + F1))):
            return _averaged(x, v, h, dW, Fext, lk, fp)
        if not ok and stiff:
            # the noise spreads the velocity beyond the range where friction is
            # linear before it relaxes: no linearization holds over this step
            r = _finish(x, v, h, dW, v, Fext - Fv, kc + lk, cv, False, code, fp)
            return r[0], r[1], r[2], r[3], r[4], True, r[6], r[7]
    if fp[FP_SECANT] == 0.0:
        return _finish(x, v, h, dW, v, Fext - Fv, kc + lk, cv, False, code, fp)
    # predictor (semi-implicit in the friction slope, stable for any h F'/m)
    vp = v + ((Fext - Fv) * h + sig * dW) / (m + cv * h)
    xp = x + 0.5 * h * (v + vp)
    dvp, dxp = vp - v, xp - x
    cs = cv
    Fm = Fv  # constant part of the linearized friction at v: F(v) + cs (v' - v)
    if abs(dvp) > 1e-9 * (abs(v) + vfl) and not (code == PAPER and vp <= 0.0):
        Fw = fric_vr(code, vp, F0, F1, v1, vs, vr)[0]
        cs = max((Fw - Fv) / dvp, 0.0)
        if fmode == FMEAN_PATH:
            # exact mean of F along the predicted straight path (a sign flip inside the
            # step is weighted by the time spent on each side, not by the trapezoid)
            Fm = fric_path_mean_vr(code, v, vp, Fv, Fw, cv, c2v, F1, fp[FP_VRPM]) - 0.5 * cs * dvp
        elif fmode == FMEAN_BRIDGE:
            S = sig * math.sqrt(h) / m
            if code == SMOOTH and S > 1e4 * v1 * math.exp(-F0 / F1) and (
                    v * vp <= 0.0 or min(abs(v), abs(vp)) < 2.5 * S):
                Fm = bridge_mean_log_coulomb(v, vp, S, F0, F1, v1) - 0.5 * cs * dvp
            else:
                Fm = (fric_path_mean_vr(code, v, vp, Fv, Fw, cv, c2v, F1, fp[FP_VRPM]) - 0.5 * cs * dvp
                      + c2v * S * S / 12.0)
    K = kc + lk
    if F2 > 0.0 and abs(dxp) > 1e-9 * a:
        if abs(dxp) <= a * _INV_PI:
            K = kc + (_lattice_force(xp, fp) - L) / dxp
        else:
            th = x * fp[FP_KA] + fp[FP_DPHI]
            kdx = dxp * fp[FP_KA]
            Lav = F2 * (cth - math.cos(th + kdx)) / kdx  # cth = cos(th), from the sincos at x
            return _finish(x, v, h, dW, v, Fext + L - Lav - Fm, kc, cs, True, code, fp)
    return _finish(x, v, h, dW, v, Fext - Fm, K, cs, False, code, fp)


@njit(cache=True, error_model="numpy")
def _finish(x, v, h, dW, vref, f, K, c, frozen, code, fp):
    """Linearized exact step with force ``f`` at ``(x, v)``, stiffness ``K``, damping ``c``.

    Falls back to the frozen lattice (stiffness ``k_c``) when ``K < 0`` would
    grow beyond ``MU_MAX`` or the step leaves the range ``a/pi`` in which a
    lattice linearization holds. Returns the step tuple (see module doc).
    """
    kc, im, F2, a = fp[FP_KC], fp[FP_INVM], fp[FP_F2], fp[FP_A]
    sm = fp[FP_SM]
    ok = False
    if F2 > 0.0 and not frozen:
        dxm, dvm, qx, qv, rxx, rxv, rvv, ok = _lin_step(h, K, c, im, v, f * im, sm)
        ok = ok and abs(dxm + qx * dW) <= a * _INV_PI
    if not ok:
        frozen = F2 > 0.0
        dxm, dvm, qx, qv, rxx, rxv, rvv, ok = _lin_step(h, kc, c, im, v, f * im, sm)
    dx = dxm + qx * dW
    dv = dvm + qv * dW
    refine = _criteria(v, dx, dv, vref, qx, qv, h, fp)
    if code == PAPER and v + dv <= 0.0:
        refine = True
    return dx, dv, rxx, rxv, rvv, refine, OK, frozen


@njit(cache=True, error_model="numpy")
def step_inertial_euler(x, v, t, h, dW, u_mid, code, fp):
    """Euler-Maruyama step of the inertial model (forces at the step start)."""
    m = fp[FP_M]
    L, _ = _lattice(x, fp)
    Fext = fp[FP_KC] * (u_mid - x) - L
    Fv, _, _ = fric(code, v, fp[FP_F0], fp[FP_F1], fp[FP_V1], fp[FP_VS])
    dx = h * v
    dv = h * (Fext - Fv) / m + fp[FP_SIG] / m * dW
    refine = _criteria(v, dx, dv, v, 0.0, fp[FP_SIG] / m, h, fp)
    if code == PAPER and v + dv <= 0.0:
        refine = True
    return dx, dv, 0.0, 0.0, 0.0, refine, OK, False


@njit(cache=True, error_model="numpy")
def _implicit_residual(y, x, v, h, noise, u_mid, code, fp):
    kc, m = fp[FP_KC], fp[FP_M]
    L, lk = _lattice(x + h * y, fp)
    Fy, cy, _ = fric(code, y, fp[FP_F0], fp[FP_F1], fp[FP_V1], fp[FP_VS])
    G = m * (y - v) - h * (kc * (u_mid - x - h * y) - L - Fy) - noise
    return G, m + h * (kc * h + lk * h + cy), cy


@njit(cache=True, error_model="numpy")
def step_inertial_implicit(x, v, t, h, dW, u_mid, code, fp):
    """Drift-implicit (backward) Euler step of the inertial model.

    ``v' `` solves ``m (v' - v) = h F(x + h v', v') + sqrt(D) dW``; the scalar
    equation is bracketed and solved by Newton steps kept inside the bracket
    (bisection otherwise). A root not found stops the path (``newton-failed``).
    """
    m = fp[FP_M]
    vfl = fp[FP_VFLOOR]
    noise = fp[FP_SIG] * dW
    y = v if not (code == PAPER and v <= 0.0) else vfl
    G, dG, cy = _implicit_residual(y, x, v, h, noise, u_mid, code, fp)
    # bracket the root: G increases with y wherever m + h^2 (k_c + L') > 0
    lo, hi = y, y
    glo, ghi = G, G
    step = abs(G) / max(dG, m) + 1e-12 * (abs(v) + vfl)
    found = G == 0.0
    for _ in range(200):
        if found or (glo < 0.0 < ghi):
            break
        if G > 0.0:
            lo = lo - step
            if code == PAPER and lo <= 0.0:
                lo = 0.5 * (hi if hi > 0.0 else y)
            glo = _implicit_residual(lo, x, v, h, noise, u_mid, code, fp)[0]
            if glo > 0.0:
                hi, ghi = lo, glo
        else:
            hi = hi + step
            ghi = _implicit_residual(hi, x, v, h, noise, u_mid, code, fp)[0]
            if ghi < 0.0:
                lo, glo = hi, ghi
        step *= 2.0
    conv = found
    if not found and glo < 0.0 < ghi:
        y = 0.5 * (lo + hi)
        gprev = math.inf
        for _ in range(400):
            G, dG, cy = _implicit_residual(y, x, v, h, noise, u_mid, code, fp)
            if G == 0.0:
                conv = True
                break
            if G < 0.0:
                lo = y
            else:
                hi = y
            if hi - lo <= 4e-16 * max(abs(lo), abs(hi)) + 1e-300:
                conv = True
                break
            # Newton while it halves |G|, bisection otherwise (steep friction near v = 0)
            yn = y - G / dG if dG > 0.0 else 0.5 * (lo + hi)
            if not lo < yn < hi or abs(G) > 0.5 * gprev:
                yn = 0.5 * (lo + hi)
            gprev = abs(G)
            if abs(yn - y) <= 1e-13 * (abs(yn) + 1e-6 * vfl):
                y = yn
                conv = True
                break
            y = yn
    if not conv:
        return 0.0, 0.0, 0.0, 0.0, 0.0, False, FAIL_NEWTON, False
    _, _, cy = _implicit_residual(y, x, v, h, noise, u_mid, code, fp)
    dx = h * y
    dv = y - v
    qv = fp[FP_SIG] / (m + h * cy)
    refine = _criteria(v, dx, dv, v, h * qv, qv, h, fp)
    return dx, dv, 0.0, 0.0, 0.0, refine, OK, False


@njit(cache=True, error_model="numpy")
def slaved_velocity(x, u, code, fp):
    """Velocity at which friction balances spring and lattice force at ``x``."""
    L, _ = _lattice(x, fp)
    return fric_inv(code, fp[FP_KC] * (u - x) - L, fp[FP_F0], fp[FP_F1], fp[FP_V1], fp[FP_VS])


@njit(cache=True, error_model="numpy")
def _od_drift(x, u_mid, code, fp):
    kc, F0, F1, v1, vs, sig = fp[FP_KC], fp[FP_F0], fp[FP_F1], fp[FP_V1], fp[FP_VS], fp[FP_SIG]
    L, lk = _lattice(x, fp)
    Vs = fric_inv(code, kc * (u_mid - x) - L, F0, F1, v1, vs)
    _, cs, c2 = fric(code, Vs, F0, F1, v1, vs)
    K = kc + lk
    # Ito noise-induced drift of the Smoluchowski-Kramers limit, -sig^2 c_x / (2 c^3)
    S = sig * sig * K * c2 / (2.0 * cs**4)
    return Vs, cs, K, S


@njit(cache=True, error_model="numpy")
def step_overdamped_exp(x, v, t, h, dW, u_mid, code, fp):
    """Exponential Euler step of the overdamped model (``v`` is not a state)."""
    Vs, cs, K, S = _od_drift(x, u_mid, code, fp)
    sc = fp[FP_SIG] / cs
    kc, F2, a = fp[FP_KC], fp[FP_F2], fp[FP_A]
    frozen = False
    z = -h * K / cs
    if z > MU_MAX or abs(h * (Vs + S) * phi1_real(z) + sc * phi1_real(z) * dW) > a / math.pi:
        frozen = F2 > 0.0
        z = -h * kc / cs
    p1 = phi1_real(z)
    dx = h * p1 * (Vs + S) + sc * p1 * dW
    r = math.sqrt(h * max(phi1_real(2.0 * z) - p1 * p1, 0.0)) * sc
    Keff = kc if frozen else K
    # the slaved velocity changes by -K dx / c over the step
    refine = _criteria(Vs, dx, -Keff * dx / cs, Vs, sc * p1, Keff * sc * p1 / cs, h, fp)
    return dx, 0.0, r, 0.0, 0.0, refine, OK, frozen


@njit(cache=True, error_model="numpy")
def step_overdamped_euler(x, v, t, h, dW, u_mid, code, fp):
    """Euler-Maruyama step of the overdamped model."""
    Vs, cs, K, S = _od_drift(x, u_mid, code, fp)
    qx = fp[FP_SIG] / cs
    dx = h * (Vs + S) + qx * dW
    refine = _criteria(Vs, dx, -K * dx / cs, Vs, qx, K * qx / cs, h, fp)
    return dx, 0.0, 0.0, 0.0, 0.0, refine, OK, False
