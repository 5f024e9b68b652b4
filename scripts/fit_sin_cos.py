#!/usr/bin/env python3
"""Constants of nmpc::sin_cos (include/nmpc/sin_cos.hpp), derived here.

1. The argument reduction x = k pi/2 + r, |r| <= pi/4: pi/2 split into three
   doubles P1 + P2 + P3 (Cody-Waite). P1 and P2 keep 33 significant bits, so
   k * P1 and k * P2 are exact for |k| < 2^20, and x - k * P1 is exact
   (Sterbenz: x and k * P1 are within a factor 2 of each other for k != 0).
   P3 is the next 53 bits: the split carries 119 bits of pi/2.
2. The kernels on [-pi/4, pi/4], in z = r^2:
     sin r = r + r^3 S(z),           S of degree 5 (through r^13),
     cos r = 1 - z/2 + z^2 C(z),     C of degree 5 (through r^14),
   each fitted for the least maximum RELATIVE error of the whole kernel by
   Lawson's iteration (iteratively reweighted least squares, which converges
   to the minimax fit) on Chebyshev nodes, in 60-digit arithmetic; then the
   coefficients rounded to double and the kernels' error re-measured with the
   rounded coefficients (exact arithmetic, dense grid).
Prints the constants as C++ hexadecimal literals. Needs mpmath.
"""
import mpmath as mp

mp.mp.dps = 60
HALF_PI = mp.pi / 2
R_MAX = mp.pi / 4
Z_MAX = R_MAX ** 2
DEGREE = 5  # polynomial degree in z: 6 coefficients each
X_MAX = 1024  # the reduced range |x| <= X_MAX (kSinCosReducedMax); libm beyond


def round_to_bits(v, bits):
    """v rounded to `bits` significant bits (a double for bits <= 53)."""
    m, e = mp.frexp(v)  # v = m 2^e, 0.5 <= |m| < 1
    return mp.ldexp(mp.nint(mp.ldexp(m, bits)), e - bits)


def cody_waite():
    p1 = round_to_bits(HALF_PI, 33)
    p2 = round_to_bits(HALF_PI - p1, 33)
    p3 = round_to_bits(HALF_PI - p1 - p2, 53)
    return p1, p2, p3, HALF_PI - p1 - p2 - p3


def solve(a, b):
    return mp.lu_solve(mp.matrix(a), mp.matrix(b))


def lawson_fit(target, weight, nodes=400, iterations=60):
    """Coefficients c of sum c_j z^j minimising max_z |weight(z) (poly(z) - target(z))|."""
    zs = [Z_MAX * (1 - mp.cos(mp.pi * (i + mp.mpf(0.5)) / nodes)) / 2 for i in range(nodes)]
    t = [target(z) for z in zs]
    w = [weight(z) for z in zs]
    lam = [mp.mpf(1) / nodes] * nodes
    n = DEGREE + 1
    coef = None
    for _ in range(iterations):
        a = [[mp.mpf(0)] * n for _ in range(n)]
        b = [mp.mpf(0)] * n
        for z, ti, wi, li in zip(zs, t, w, lam):
            pw = [z ** j for j in range(n)]
            for i in range(n):
                b[i] += li * wi * wi * pw[i] * ti
                for j in range(n):
                    a[i][j] += li * wi * wi * pw[i] * pw[j]
        coef = solve(a, b)
        err = [abs(wi * (sum(coef[j] * z ** j for j in range(n)) - ti)) for z, ti, wi in zip(zs, t, w)]
        total = sum(li * e for li, e in zip(lam, err))
        lam = [li * e / total for li, e in zip(lam, err)]
    return [coef[j] for j in range(n)]


def sin_target(z):
    r = mp.sqrt(z)
    return (mp.sin(r) - r) / r ** 3 if z > 0 else mp.mpf(-1) / 6


def sin_weight(z):  # relative error of the kernel: r^3 / sin r
    r = mp.sqrt(z)
    return r ** 3 / mp.sin(r) if z > 0 else mp.mpf(0)


def cos_target(z):
    r = mp.sqrt(z)
    return (mp.cos(r) - 1 + z / 2) / z ** 2 if z > 0 else mp.mpf(1) / 24


def cos_weight(z):
    return z ** 2 / mp.cos(mp.sqrt(z))


def kernel_error(coef, kernel, exact):
    """Max relative error (in units of 2^-53) of the kernel with double coefficients, exact arithmetic."""
    worst = mp.mpf(0)
    for i in range(1, 4001):
        r = R_MAX * i / 4000
        z = r * r
        p = sum(mp.mpf(c) * z ** j for j, c in enumerate(coef))
        worst = max(worst, abs(kernel(r, z, p) / exact(r) - 1))
    return worst * mp.mpf(2) ** 53


def closest_approach(x_max, rest):
    """Over the doubles d nearest k pi/2, 0 < k pi/2 <= x_max (no double in the
    range is closer to a multiple): min |d - k pi/2|, the reduction's worst
    cancellation, its k, and the largest truncation error k |rest| relative to
    |d - k pi/2|."""
    worst, at, ratio = mp.mpf(1), 0, mp.mpf(0)
    for k in range(1, int(x_max / HALF_PI) + 1):
        r = abs(mp.mpf(float(k * HALF_PI)) - k * HALF_PI)
        ratio = max(ratio, k * abs(rest) / r)
        if r < worst:
            worst, at = r, k
    return worst, at, ratio


def hexd(v):
    return float(v).hex()


def main():
    p1, p2, p3, rest = cody_waite()
    print("// Cody-Waite split of pi/2 (33 + 33 + 53 bits; remainder %s)" % mp.nstr(rest, 3))
    for name, v in (("kHalfPi1", p1), ("kHalfPi2", p2), ("kHalfPi3", p3)):
        assert mp.mpf(float(v)) == v
        print("constexpr double %s = %s;  // %s" % (name, hexd(v), mp.nstr(v, 20)))
    print("constexpr double kTwoOverPi = %s;" % hexd(2 / mp.pi))
    r_min, k_min, ratio = closest_approach(X_MAX, rest)
    k_max = int(X_MAX / HALF_PI + mp.mpf(0.5))
    print("// |x| <= %s: k <= %d; the closest double to a multiple of pi/2 is %s (2^%s) from"
          " k = %d's;" % (X_MAX, k_max, mp.nstr(r_min, 3), mp.nstr(mp.log(r_min, 2), 4), k_min))
    print("// the split's truncation k |remainder| relative to |r|: at most 2^%s"
          % mp.nstr(mp.log(ratio, 2), 4))
    s = [float(c) for c in lawson_fit(sin_target, sin_weight)]
    c = [float(c) for c in lawson_fit(cos_target, cos_weight)]
    es = kernel_error(s, lambda r, z, p: r + r ** 3 * p, mp.sin)
    ec = kernel_error(c, lambda r, z, p: 1 - z / 2 + z ** 2 * p, mp.cos)
    print("// sin r = r + r^3 S(z): max relative error %s * 2^-53 on [-pi/4, pi/4]" % mp.nstr(es, 3))
    for j, v in enumerate(s):
        print("constexpr double kSin%d = %s;  // %r" % (j, v.hex(), v))
    print("// cos r = 1 - z/2 + z^2 C(z): max relative error %s * 2^-53 on [-pi/4, pi/4]" % mp.nstr(ec, 3))
    for j, v in enumerate(c):
        print("constexpr double kCos%d = %s;  // %r" % (j, v.hex(), v))


if __name__ == "__main__":
    main()
