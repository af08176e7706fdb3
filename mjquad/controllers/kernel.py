"""The compiled control step shared by every controller (one code path for one vehicle and a population).

One call computes, for each of N vehicles: the fuzzy multipliers (optional), the altitude channel, the outer
x/y loop with its command filter (optional, per vehicle), the roll/pitch/yaw laws, the mixer with clipping,
and Omega_r for the next sample (erratum E29). The laws are MODEL_AND_CONTROL.md §4.2 (back-stepping) and §5
(IOFL); they differ only in how the virtual input v of a channel is formed:

    back-stepping  z1 = xd - x,  z2 = x' - xd' - ka z1,  v = z1 - kb z2 + xd'' + ka (xd' - x') [+ ka' z1]
    IOFL           e = xd - x,   e' = xd' - x',          v = xd'' + c1 e' + c0 e

Array layouts (documented once here, filled by mjquad.controllers.base):
    X (N, 12) paper state;  ref (N, 6, 3) [phi, theta, psi, z, x, y] x [value, d1, d2]
    gains (N, 18) per channel (ka, kb) or (c1, c0) in channel order (12), then the integral gains ki of phi,
                 theta, psi, z, x, y (6; 0: no integral action in that channel; back-stepping form only)
    pv (15,) [m, g, a1, a2, a3, a4, a5, b1, b2, b3, s1..s4 spin signs, arm l]
    Ainv, A (4, 4): the mixer's wrench-form allocation;  wlim (2,) bounds on Omega^2;  priority: bool
    cfg (23,) [form (0 BS, 1 IOFL), tilt_max, fuzzy, compensate, error_mode, tau_k, dt, (unused), min_cos,
                 filter omega (rad/s), filter zeta, integral authority of phi, theta, psi, z, x, y (6),
                 integral input band of the same (6)]

Integral back-stepping (channels with ki > 0; MODEL_AND_CONTROL.md §4.4): chi = int z1 dt enters the first
step's virtual rate, alpha = xd' + ka z1 + ki chi, so z2 = x' - alpha and v gains ki kb chi + ki z1;
V = (ki chi^2 + z1^2 + z2^2) / 2 obeys V' = -ka z1^2 - kb z2^2. Anti-windup: the integral's share ki kb chi
of v is clamped to the channel's authority, chi integrates the error clipped to the channel's band (a large
transient such as a 1 m reference step winds it up less; a small steady error is integrated in full), and
chi is frozen while the last step saturated a rotor and the error would grow |chi|. chi advances by forward
Euler over the control period after its use.

The laws compute the paper's U (U2, U3 force differences); the output is the body wrench
[U1, l U2, l U3, U4] (N, N m), the contract's Command.wrench. Two entry points: :func:`control_law` (the
public ``compute`` path: the wrench only; simulate mixes and calls :func:`observe_speeds`) and
:func:`control_step` (the fast path: the law, the same mixer function, Omega_r in one compiled call). Both
give the same numbers bit for bit. A body-wrench vehicle's fast path is :func:`control_step_box` (the same
law, the mixer's per-actuator variant; wlim is then (2, 4), each actuator's ctrlrange).

:func:`control_step`, :func:`control_law`, :func:`_channel` and :func:`observe_speeds` are inlined into their
compiled callers (numba's IR inlining: the same operations in the same order, so the same numbers): a call of
one of them passes each array argument as a struct on the stack with its reference count, which in the batch's
hook (mjquad.sim.cloop_batch) cost about as much as the law itself (thread CPU of one vehicle's control step
~1030 -> ~570 ns, measured).
    Phi (2, 2), Gam (2,) command filter;  table, grid: fuzzy lookup table;  sched (8,) [E0..E3, D0..D3]
    cs (N, CS_SIZE) controller state (see CS_*);  out (N, OUT_SIZE) results (see OUT_*)
"""
from __future__ import annotations

import numba
import numpy as np

from mjquad.controllers.position import attitude_command
from mjquad.controllers.schedule import channel_inputs, lut_eval, smooth, smooth_rate, y_to_mu
from mjquad.vehicle.mixer import mix_row as _mix_row_call
from mjquad.vehicle.mixer import mix_row_box

# controller state columns
CS_PHI_F, CS_DPHI_F, CS_TH_F, CS_DTH_F, CS_OMEGA_R = 0, 1, 2, 3, 4
CS_MU = 5            # 5..8: smoothed fuzzy multipliers of phi, theta, psi, z
CS_INIT = 9          # 0 until the first step has run
CS_POSLOOP = 10      # 1: outer x/y loop on for this vehicle
CS_CHI = 11          # 11..16: integrals of the errors of phi, theta, psi, z, x, y (integral back-stepping)
CS_SAT = 17          # 1.0 when the last step saturated a rotor
CS_SIZE = 18
# output columns
OUT_U = 0            # 0..3 commanded body wrench [T, tau_x, tau_y, tau_z]
OUT_UA = 4           # 4..7 applied body wrench
OUT_OMEGA = 8        # 8..11 rotor speeds, rad/s
OUT_SAT = 12         # 1.0 when a rotor was clipped
OUT_GAINS = 13       # 13..20 gains used (k1..k8 or c-pairs), after scheduling
OUT_V = 21           # 21..24 Lyapunov functions of phi, theta, psi, z
OUT_REF = 25         # 25..30 the attitude reference used for phi and theta (value, d1, d2 each)
OUT_SIZE = 31

_TWO_PI = 2.0 * np.pi


def inlined(fn):
    """The compiled function ``fn`` (a numba dispatcher of another module) compiled again from its own Python
    source to be inlined into its compiled callers (see the module doc: the same operations in the same order,
    no call boundary); only compiled callers use it."""
    return numba.njit(inline="always")(fn.py_func)


mix_row = inlined(_mix_row_call)


@numba.njit(cache=True)
def _wrap(a):
    return np.pi - np.mod(np.pi - a, _TWO_PI)


@numba.njit(cache=True)
def _virtual(form, ka, kb, e, ed, rdd, kdot_a):
    """Virtual input v and Lyapunov function V of one channel; e = xd - x, ed = xd' - x'."""
    if form == 0:
        z1 = e
        z2 = -ed - ka * z1
        v = z1 - kb * z2 + rdd + ka * ed + kdot_a * z1
        return v, 0.5 * (z1 * z1 + z2 * z2)
    return rdd + ka * ed + kb * e, 0.5 * (e * e + ed * ed)


@numba.njit(cache=True)
def _integral(cs, c, ki, ka, kb, e, ed, dt, limit, band, v, V):
    """Integral back-stepping of channel c (0..5: phi, theta, psi, z, x, y) with ki > 0: returns (v, V) of
    the plain law _virtual(form 0) corrected by chi = cs[CS_CHI + c], and advances chi."""
    col = CS_CHI + c
    chi = cs[col]
    z2 = -ed - ka * e - ki * chi
    v = v + ki * kb * chi + ki * e
    V = 0.5 * (ki * chi * chi + e * e + z2 * z2)
    new = chi + dt * min(band, max(-band, e))
    if cs[CS_SAT] > 0.5 and abs(new) > abs(chi):
        new = chi
    bound = limit / (ki * kb)
    cs[col] = min(bound, max(-bound, new))
    return v, V


@numba.njit(cache=True)
def _schedule(cs, col, first, table, e, ed, E, D, error_mode, dt, tau):
    """Advance the smoothed multiplier in cs[col]; return (mu used at this step, its rate dmu/dt)."""
    sigma, rho = channel_inputs(e, ed, E, D, error_mode)
    raw = y_to_mu(lut_eval(table, sigma, rho))
    if first:
        cs[col] = raw
    mu = cs[col]
    cs[col] = smooth(mu, raw, dt, tau)
    return mu, smooth_rate(mu, raw, tau)


@numba.njit(cache=True, inline="always")
def observe_speeds(cs, om, pv):
    """Omega_r (E29) for the next sample from the rotor speeds om (N, 4) rad/s that were applied."""
    for n in range(om.shape[0]):
        cs[n, CS_OMEGA_R] = pv[10] * om[n, 0] + pv[11] * om[n, 1] + pv[12] * om[n, 2] + pv[13] * om[n, 3]


@numba.njit(cache=True)
def observe_saturation(cs, sat):
    """Whether each vehicle's last step saturated a rotor, sat (N,) bool (the integrators' anti-windup)."""
    for n in range(sat.shape[0]):
        cs[n, CS_SAT] = 1.0 if sat[n] else 0.0


@numba.njit(cache=True, inline="always")
def control_step(X, ref, gains, pv, Ainv, A, wlim, priority, cfg, Phi, Gam, table, sched, cs, out):
    """The fast path: control_law, then mixing (the mixer's mix_row with the given allocation, reading and
    writing the columns of out) and Omega_r."""
    control_law(X, ref, gains, pv, cfg, Phi, Gam, table, sched, cs, out)
    om = out[:, OUT_OMEGA:OUT_OMEGA + 4]
    for n in range(X.shape[0]):
        sat = mix_row(out[n, OUT_U:OUT_U + 4], Ainv, A, wlim[0], wlim[1], priority, om[n],
                      out[n, OUT_UA:OUT_UA + 4])
        out[n, OUT_SAT] = 1.0 if sat else 0.0
        cs[n, CS_SAT] = out[n, OUT_SAT]
    observe_speeds(cs, om, pv)


@numba.njit(cache=True)
def control_step_box(X, ref, gains, pv, Ainv, A, lim, priority, cfg, Phi, Gam, table, sched, cs, out):
    """control_step for a body-wrench vehicle: the same law, then :func:`mix_row_box` (each actuator clipped
    to its ctrlrange, lim (2, 4)); ``priority`` is unused (a body wrench has no priority mode). Omega_r is 0
    (its spin signs in pv are 0)."""
    control_law(X, ref, gains, pv, cfg, Phi, Gam, table, sched, cs, out)
    om = out[:, OUT_OMEGA:OUT_OMEGA + 4]
    for n in range(X.shape[0]):
        sat = mix_row_box(out[n, OUT_U:OUT_U + 4], Ainv, A, lim, om[n], out[n, OUT_UA:OUT_UA + 4])
        out[n, OUT_SAT] = 1.0 if sat else 0.0
        cs[n, CS_SAT] = out[n, OUT_SAT]
    observe_speeds(cs, om, pv)


@numba.njit(cache=True, inline="always")
def _channel(cs_n, col, first, fuzzy, compensate, table, e, ed, rdd, g_a, g_b, E, D, error_mode, dt, tau, form,
             c, ki, limit, band):
    """(v, ka, kb, V) of one channel: its multiplier (fuzzy) or 1, the gains it scales, the law, and the
    integral action of channel c (0..5) when its gain ki > 0 (authority limit, input band)."""
    mu, kdot = 1.0, 0.0
    if fuzzy:
        mu, kdot = _schedule(cs_n, col, first, table, e, ed, E, D, error_mode, dt, tau)
    ka, kb = mu * g_a, mu * g_b
    v, V = _virtual(form, ka, kb, e, ed, rdd, kdot * g_a if compensate else 0.0)
    if ki > 0.0:
        v, V = _integral(cs_n, c, ki, ka, kb, e, ed, dt, limit, band, v, V)
    return v, ka, kb, V


@numba.njit(cache=True, inline="always")
def control_law(X, ref, gains, pv, cfg, Phi, Gam, table, sched, cs, out):
    """The laws for N vehicles: writes OUT_U (the body wrench), OUT_GAINS, OUT_V and OUT_REF of out."""
    form = int(cfg[0])
    tilt_max, fuzzy, compensate = cfg[1], cfg[2] > 0.5, cfg[3] > 0.5
    error_mode, tau_k, dt, min_cos = cfg[4] > 0.5, cfg[5], cfg[6], cfg[8]
    wf, zf = cfg[9], cfg[10]
    m, g = pv[0], pv[1]
    a1, a2, a3, a4, a5, b1, b2, b3 = pv[2], pv[3], pv[4], pv[5], pv[6], pv[7], pv[8], pv[9]
    arm = pv[14]
    for n in range(X.shape[0]):
        x = X[n]
        first = cs[n, CS_INIT] < 0.5
        # errors of psi and z (their references are given)
        e_psi = _wrap(ref[n, 2, 0] - x[4])
        e_z = ref[n, 3, 0] - x[6]
        # altitude first: the outer loop needs v4
        v4, ka, kb, V4 = _channel(cs[n], CS_MU + 3, first, fuzzy, compensate, table, e_z, ref[n, 3, 1] - x[7],
                                  ref[n, 3, 2], gains[n, 6], gains[n, 7], sched[3], sched[7], error_mode, dt, tau_k,
                                  form, 3, gains[n, 15], cfg[14], cfg[20])
        out[n, OUT_GAINS + 6], out[n, OUT_GAINS + 7], out[n, OUT_V + 3] = ka, kb, V4
        # attitude references: given, or from the outer loop through the command filter
        r_phi0, r_phi1, r_phi2 = ref[n, 0, 0], ref[n, 0, 1], ref[n, 0, 2]
        r_th0, r_th1, r_th2 = ref[n, 1, 0], ref[n, 1, 1], ref[n, 1, 2]
        if cs[n, CS_POSLOOP] > 0.5:
            ax, _ = _virtual(form, gains[n, 8], gains[n, 9], ref[n, 4, 0] - x[8], ref[n, 4, 1] - x[9],
                             ref[n, 4, 2], 0.0)
            ay, _ = _virtual(form, gains[n, 10], gains[n, 11], ref[n, 5, 0] - x[10], ref[n, 5, 1] - x[11],
                             ref[n, 5, 2], 0.0)
            if gains[n, 16] > 0.0:
                ax, _ = _integral(cs[n], 4, gains[n, 16], gains[n, 8], gains[n, 9], ref[n, 4, 0] - x[8],
                                  ref[n, 4, 1] - x[9], dt, cfg[15], cfg[21], ax, 0.0)
            if gains[n, 17] > 0.0:
                ay, _ = _integral(cs[n], 5, gains[n, 17], gains[n, 10], gains[n, 11], ref[n, 5, 0] - x[10],
                                  ref[n, 5, 1] - x[11], dt, cfg[16], cfg[22], ay, 0.0)
            phd, thd = attitude_command(ax, ay, v4, x[4], g, tilt_max)
            if first:
                cs[n, CS_PHI_F], cs[n, CS_DPHI_F] = phd, 0.0
                cs[n, CS_TH_F], cs[n, CS_DTH_F] = thd, 0.0
            if wf == 0.0:   # no command filter: this sample's command, derivatives zero
                r_phi0, r_phi1, r_phi2 = phd, 0.0, 0.0
                r_th0, r_th1, r_th2 = thd, 0.0, 0.0
            # filter outputs at this sample, then advance the filter with the new command
            for j in range(2 if wf > 0.0 else 0):
                c0 = CS_PHI_F + 2 * j
                u = phd if j == 0 else thd
                f, fd = cs[n, c0], cs[n, c0 + 1]
                fdd = wf * wf * (u - f) - 2.0 * zf * wf * fd
                if j == 0:
                    r_phi0, r_phi1, r_phi2 = f, fd, fdd
                else:
                    r_th0, r_th1, r_th2 = f, fd, fdd
                cs[n, c0] = Phi[0, 0] * f + Phi[0, 1] * fd + Gam[0] * u
                cs[n, c0 + 1] = Phi[1, 0] * f + Phi[1, 1] * fd + Gam[1] * u
        out[n, OUT_REF + 0], out[n, OUT_REF + 1], out[n, OUT_REF + 2] = r_phi0, r_phi1, r_phi2
        out[n, OUT_REF + 3], out[n, OUT_REF + 4], out[n, OUT_REF + 5] = r_th0, r_th1, r_th2
        # roll, pitch, yaw
        v0, ka, kb, V = _channel(cs[n], CS_MU + 0, first, fuzzy, compensate, table, r_phi0 - x[0], r_phi1 - x[1],
                                 r_phi2, gains[n, 0], gains[n, 1], sched[0], sched[4], error_mode, dt, tau_k, form,
                                 0, gains[n, 12], cfg[11], cfg[17])
        out[n, OUT_GAINS + 0], out[n, OUT_GAINS + 1], out[n, OUT_V + 0] = ka, kb, V
        v1, ka, kb, V = _channel(cs[n], CS_MU + 1, first, fuzzy, compensate, table, r_th0 - x[2], r_th1 - x[3],
                                 r_th2, gains[n, 2], gains[n, 3], sched[1], sched[5], error_mode, dt, tau_k, form,
                                 1, gains[n, 13], cfg[12], cfg[18])
        out[n, OUT_GAINS + 2], out[n, OUT_GAINS + 3], out[n, OUT_V + 1] = ka, kb, V
        v2, ka, kb, V = _channel(cs[n], CS_MU + 2, first, fuzzy, compensate, table, e_psi, ref[n, 2, 1] - x[5],
                                 ref[n, 2, 2], gains[n, 4], gains[n, 5], sched[2], sched[6], error_mode, dt, tau_k,
                                 form, 2, gains[n, 14], cfg[13], cfg[19])
        out[n, OUT_GAINS + 4], out[n, OUT_GAINS + 5], out[n, OUT_V + 2] = ka, kb, V
        Wr = cs[n, CS_OMEGA_R]
        U1 = (v0 - a1 * x[3] * x[5] + a2 * x[3] * Wr) / b1
        U2 = (v1 - a3 * x[1] * x[5] - a4 * x[1] * Wr) / b2
        U3 = (v2 - a5 * x[1] * x[3]) / b3
        U0 = m * (g + v4) / max(np.cos(x[0]) * np.cos(x[2]), min_cos)
        cs[n, CS_INIT] = 1.0
        out[n, OUT_U + 0] = U0
        out[n, OUT_U + 1] = arm * U1
        out[n, OUT_U + 2] = arm * U2
        out[n, OUT_U + 3] = U3
