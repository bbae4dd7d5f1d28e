/*
 * The reference problem (docs/paper-values.md, "Reference problem";
 * benchmarks/reference_problem.toml) as the minimal hand-written C loop: the baseline of
 * benchmarks/reference_problem_speed.py.  Written from the problem's definition alone (no
 * code of the project is used), so it is also an independent check of the core's numbers.
 *
 *   plants:     J th'' + B th' = tau - tau_reac, both sides, at rest at th = 0
 *   controller: C(s) = (a1 s + a0)(J s + B) / (2 s (s + a2)), a2 = 2 wc, a1 = 2 wc^2,
 *               a0 = wc^3; Tustin at Ts, direct form II transposed;
 *               e = enc(th_m) - enc(th_s), tau_m = -C e, tau_s = +C e, held for the period
 *   encoder:    enc(th) = floor(th / q) q, q = 2 pi / 2^20
 *   operator:   tau_reac_m = -(Kh (th_ref(t) - th_m) - Dh om_m), th_ref = 0.5 sin(2 pi 0.5 t)
 *   wall:       tau_reac_s = Ke (th_s - th_w) + De om_s when th_s > th_w, else 0
 *   integrator: n_sub semi-implicit Euler sub-steps per period, every input at the
 *               sub-step's start: om += dt (tau - tau_reac - B om) / J; th += dt om
 *
 * out[0..2] = th_m(end), th_s(end), rms(th_m - th_s) over the samples after each period.
 */
#include <math.h>

void reference_hand(double duration, double *out)
{
    const double J = 5.1e-5, B = 1.77e-4, ts = 200e-6, wc = 700.0;
    const double Kh = 2.0, Dh = 0.05, amp = 0.5, f_op = 0.5;
    const double th_w = 0.2, Ke = 50.0, De = 0.1;
    const int n_sub = 10;
    const double dt = ts / n_sub, q = 2.0 * M_PI / 1048576.0, w_op = 2.0 * M_PI * f_op;
    const long n = (long)(duration / ts + 0.5);

    /* Tustin of N(s)/D(s): N = a1 J s^2 + (a1 B + a0 J) s + a0 B, D = 2 s^2 + 2 a2 s */
    const double a2 = 2.0 * wc, a1 = 2.0 * wc * wc, a0 = wc * wc * wc, K = 2.0 / ts, K2 = K * K;
    const double n2 = a1 * J, n1 = a1 * B + a0 * J, n0 = a0 * B, d2 = 2.0, d1 = 2.0 * a2;
    const double g = 1.0 / (d2 * K2 + d1 * K);
    const double b0 = (n2 * K2 + n1 * K + n0) * g, b1 = (2.0 * n0 - 2.0 * n2 * K2) * g;
    const double b2 = (n2 * K2 - n1 * K + n0) * g;
    const double c1 = (-2.0 * d2 * K2) * g, c2 = (d2 * K2 - d1 * K) * g;

    double thm = 0.0, omm = 0.0, ths = 0.0, oms = 0.0, z1 = 0.0, z2 = 0.0, sum = 0.0;
    for (long k = 0; k < n; ++k) {
        const double e = floor(thm / q) * q - floor(ths / q) * q;
        const double u = b0 * e + z1;
        z1 = b1 * e - c1 * u + z2;
        z2 = b2 * e - c2 * u;
        const double tau_m = -u, tau_s = u;
        for (int i = 0; i < n_sub; ++i) {
            const double t = k * ts + i * dt;
            const double reac_m = -(Kh * (amp * sin(w_op * t) - thm) - Dh * omm);
            const double reac_s = ths > th_w ? Ke * (ths - th_w) + De * oms : 0.0;
            omm += dt * (tau_m - reac_m - B * omm) / J;
            thm += dt * omm;
            oms += dt * (tau_s - reac_s - B * oms) / J;
            ths += dt * oms;
        }
        sum += (thm - ths) * (thm - ths);
    }
    out[0] = thm;
    out[1] = ths;
    out[2] = sqrt(sum / (double)n);
}
