"""Lane-friendly sin/cos, cube root and log (integrators.lanemath): ulp errors against an
extended-precision reference, Taichi kernels (scalar and W = 1, 2, 4, 8 lanes) bit-identical
to the NumPy twins, special values and the cube root's convergence flag.

The reference is np.longdouble (x87 80-bit, 64-bit mantissa: glibc's sinl/cosl/logl/cbrtl
are accurate to about 2^-63), itself checked against Python's decimal / fractions on a
smaller set. "ulp error" is |f - ref| / ulp(ref) with ulp(ref) the spacing of the doubles
in ref's binade; < 1 means the double is one of the two neighbours of the exact value."""
from decimal import Decimal, getcontext
from fractions import Fraction

import numpy as np
import pytest

from nonschw_ti._taichi import ti
from nonschw_ti.integrators import lanemath as lm
from nonschw_ti.systems.deformed_schwarzschild import reference

LD = np.longdouble
#: the bounds this module asserts (and lanemath's header reports): max ulp error < 1 everywhere
ULP_MAX = 1.0
ULP_MEAN = 0.3
PI_DIGITS = ("3.14159265358979323846264338327950288419716939937510582097494459230781640628620899"
             "862803482534211706798214808651328230664709384460955058223172535940812848111745")


@pytest.fixture(scope="module")
def extended():
    if np.finfo(LD).nmant < 63:
        pytest.skip("np.longdouble is not x87 extended precision on this platform")
    return LD


def ulp_error(f, ref):
    """|f - ref| / ulp(ref), ref in long double (ulp of the double binade that holds ref)."""
    ref = np.asarray(ref, dtype=LD)
    _, e = np.frexp(ref)
    ulp = np.ldexp(np.ones_like(ref), (e - 53).astype(np.int32))
    return np.asarray(np.abs(np.asarray(f, dtype=LD) - ref) / ulp, dtype=np.float64)


def ulp_distance(a, b):
    """Integer ulp distance between doubles a and b."""
    def ordered(v):
        i = np.ascontiguousarray(v, dtype=np.float64).view(np.int64)
        return np.where(i < 0, np.int64(-2**63) - i, i)
    return np.abs(ordered(a) - ordered(b))


def check(name, f, ref):
    """Assert the ulp bound; print max/mean and the integer distance to the correctly rounded double."""
    err = ulp_error(f, ref)
    dist = ulp_distance(f, np.asarray(ref, dtype=LD).astype(np.float64))
    assert np.all(np.isfinite(err)), name
    print(f"{name:34s} n={err.size:8d}  max {err.max():.4f}  mean {err.mean():.4f} ulp  "
          f"correctly rounded {np.mean(dist == 0):.4f}  max distance {dist.max()}")
    assert err.max() < ULP_MAX, (name, err.max(), f[np.argmax(err)])
    assert err.mean() < ULP_MEAN, (name, err.mean())
    assert dist.max() <= 1, name
    return err


def bits(a):
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


RNG = np.random.default_rng(20240611)
HALF_PI_LD = LD(PI_DIGITS[:40]) / 2


def near_multiples(xmax, step=1):
    """The doubles nearest to k pi/2 (and their neighbours) for k = 1..xmax/(pi/2): the reduction's worst cases."""
    k = np.arange(1, int(xmax / (np.pi / 2)) + 1, step)
    near = (k.astype(LD) * HALF_PI_LD).astype(np.float64)
    return np.concatenate([np.nextafter(near, -np.inf), near, np.nextafter(near, np.inf)])


def subnormals(n):
    """Random subnormal doubles built from their bits (ti.init leaves the FPU flushing subnormal
    results to zero in this process, so they cannot be computed with arithmetic)."""
    mant = np.unique(np.round(2.0 ** RNG.uniform(0, 52, n)).astype(np.uint64))
    return mant[(mant > 0) & (mant < 2**52)].view(np.float64)


def powers_of_two(k):
    """2^k for -1074 <= k <= 1023, from the bits."""
    k = np.asarray(k, dtype=np.int64)
    normal = ((k + 1023).clip(0) << 52).astype(np.uint64)
    sub = (np.uint64(1) << (k + 1074).clip(0, 51).astype(np.uint64))
    return np.where(k >= -1022, normal, sub).view(np.float64)


SIN_SETS = {
    "theta in (0, pi)": RNG.uniform(0.0, np.pi, 400_000),
    "theta near 0 and pi": np.concatenate([10.0 ** RNG.uniform(-12, 0, 20_000), np.pi - 10.0 ** RNG.uniform(-15, 0, 20_000)]),
    "|x| <= 1e5": RNG.uniform(-1e5, 1e5, 300_000),
    "near k pi/2, |x| <= 1e5": near_multiples(1e5),
    "1e5 < |x| <= 2^19 pi/2": RNG.uniform(1e5, lm.SIN_COS_XMAX, 100_000) * RNG.choice([-1.0, 1.0], 100_000),
    "near k pi/2 up to 2^19 pi/2": near_multiples(lm.SIN_COS_XMAX, 37),
    "tiny |x| in [1e-300, 1e-3]": 10.0 ** RNG.uniform(-300, -3, 50_000) * RNG.choice([-1.0, 1.0], 50_000),
}

R_FLOWS = 10.0 ** RNG.uniform(np.log10(2.0), 4.0, 400_000)  # the radial flow's r in [2, 1e4]
T_FLOWS = np.concatenate([[0.5, 1.5], RNG.uniform(0.5, 1.5, R_FLOWS.size - 2)])  # guess^3/x
G_FLOWS = np.sqrt(R_FLOWS)  # the flow's guess sqrt(r) of b^(1/3)
X_FLOWS = G_FLOWS ** 3 / T_FLOWS  # b = r^(3/2)/t: |guess^3/b - 1| <= 0.5
CBRT_WIDE = 10.0 ** RNG.uniform(-225, 230, 300_000)

LOG_SETS = {
    "10^U(-307, 308)": 10.0 ** RNG.uniform(-307, 308, 400_000),
    "[0.5, 2]": RNG.uniform(0.5, 2.0, 300_000),
    "1 +- 1e-6": 1.0 + RNG.uniform(-1e-6, 1e-6, 50_000),
    "1 +- 2^-40": 1.0 + RNG.uniform(-2.0 ** -40, 2.0 ** -40, 50_000),
    "mantissa near sqrt(2)/2, sqrt(2)": np.concatenate([RNG.uniform(0.70, 0.71, 50_000), RNG.uniform(1.40, 1.42, 50_000)])
    * 2.0 ** RNG.integers(-50, 50, 100_000),
    "d/d0 in [1e-3, 1e6] (FLI)": 10.0 ** RNG.uniform(-3, 6, 200_000),
    "subnormal": subnormals(20_000),
    # (the smallest subnormal from its bits: once ti.init has run, even the literal 5e-324 parses to 0)
    "extremes": np.array([np.finfo(float).max, np.finfo(float).tiny, np.uint64(1).view(np.float64),
                          np.nextafter(1.0, 2.0), np.nextafter(1.0, 0.0), 2.0, 0.5, 10.0, np.e]),
}


# ---------------------------------------------------------------------------------------------
# the reference itself


def _dec_sin_cos(x: float):
    getcontext().prec = 90
    pi = Decimal(PI_DIGITS)
    X = Decimal(x)  # exact
    k = int((X / (pi / 2)).to_integral_value())
    y = X - k * pi / 2
    s = st = y
    c = ct = Decimal(1)
    for i in range(1, 45):
        st = -st * y * y / ((2 * i) * (2 * i + 1))
        ct = -ct * y * y / ((2 * i - 1) * (2 * i))
        s += st
        c += ct
    return [(s, c), (c, -s), (-s, -c), (-c, s)][k % 4]


def test_long_double_reference_is_accurate(extended):
    """sinl/cosl (at the hardest reduction cases), logl and cbrtl agree with decimal / exact rationals."""
    x = near_multiples(1e5)
    sl, cl = np.sin(x.astype(LD)), np.cos(x.astype(LD))
    hard = np.argsort(np.minimum(np.abs(sl), np.abs(cl)))[:25]
    pick = np.concatenate([hard, RNG.integers(0, x.size, 25)])
    for i in pick:
        s, c = _dec_sin_cos(float(x[i]))
        for exact, got in ((s, sl[i]), (c, cl[i])):
            assert abs(Decimal(str(got)) - exact) <= abs(exact) * Decimal(2.0 ** -62)
    getcontext().prec = 60
    for v in LOG_SETS["10^U(-307, 308)"][:100]:
        exact = Decimal(float(v)).ln()
        assert abs(Decimal(str(np.log(LD(v)))) - exact) <= abs(exact) * Decimal(2.0 ** -62)
    # cbrt: the long double root rounded to double is the correctly rounded cube root (exactly)
    for v in np.concatenate([X_FLOWS[:150], CBRT_WIDE[:150]]):
        c = float(np.cbrt(LD(v)))
        lo = (Fraction(c) + Fraction(float(np.nextafter(c, 0.0)))) / 2
        hi = (Fraction(c) + Fraction(float(np.nextafter(c, np.inf)))) / 2
        assert lo ** 3 < Fraction(float(v)) < hi ** 3


# ---------------------------------------------------------------------------------------------
# accuracy (NumPy twins; the kernels are shown bit-identical below)


@pytest.mark.parametrize("name", list(SIN_SETS))
def test_sin_cos_ulp(extended, name):
    x = SIN_SETS[name]
    s, c = lm.sin_cos_np(x)
    xl = x.astype(LD)
    check("sin " + name, s, np.sin(xl))
    check("cos " + name, c, np.cos(xl))


def test_sin_cos_special_values():
    x = np.array([0.0, -0.0, np.pi / 2, np.pi, -np.pi / 2, 3 * np.pi / 2, 2 * np.pi, 1e-300])
    s, c = lm.sin_cos_np(x)
    assert bits(s[:2]).tolist() == bits([0.0, -0.0]).tolist() and c[0] == c[1] == 1.0  # signed zero kept
    # the correctly rounded values at the doubles nearest pi/2, pi, -pi/2, 3pi/2, 2pi
    assert s[2] == 1.0 and c[2] == 6.123233995736766e-17
    assert s[3] == 1.2246467991473532e-16 and c[3] == -1.0
    assert s[4] == -1.0 and c[4] == 6.123233995736766e-17
    assert s[5] == -1.0 and c[5] == -1.8369701987210297e-16
    assert s[6] == -2.4492935982947064e-16 and c[6] == 1.0
    assert s[7] == 1e-300 and c[7] == 1.0
    # odd / even exactly
    x = RNG.uniform(-1e5, 1e5, 10_000)
    (s1, c1), (s2, c2) = lm.sin_cos_np(x), lm.sin_cos_np(-x)
    assert np.array_equal(bits(s1), bits(-s2)) and np.array_equal(bits(c1), bits(c2))
    s, c = lm.sin_cos_np(np.array([np.inf, -np.inf, np.nan]))
    assert np.isnan(s).all() and np.isnan(c).all()


def test_sin_cos_past_the_bound_degrades_gracefully(extended):
    """Documented, not a bound: past 2^19 pi/2 the Cody-Waite products are no longer exact and the
    absolute error grows like |x| 2^-53 (a few ulps of x); values stay in [-1, 1] below 2^51."""
    x = 10.0 ** RNG.uniform(np.log10(lm.SIN_COS_XMAX), 15, 50_000)
    s, c = lm.sin_cos_np(x)
    err = np.maximum(np.abs(s - np.sin(x.astype(LD))), np.abs(c - np.cos(x.astype(LD)))).astype(float)
    assert np.all(err <= x * 2.0 ** -51) and np.all(np.abs(s) <= 1.0) and np.all(np.abs(c) <= 1.0)
    assert err.max() > 1e-12  # really worse than the bound: this is why SIN_COS_XMAX is stated


def test_cbrt_near_flows_range(extended):
    """b = r^(3/2)/t with the flow's guess sqrt(r), t = guess^3/b in [0.5, 1.5]: ok and < 1 ulp,
    as accurate as flows.cbrt_pos (which is within 1 ulp)."""
    assert abs(G_FLOWS ** 3 / X_FLOWS - 1.0).max() >= 0.4999
    ref = np.cbrt(X_FLOWS.astype(LD))
    c, ok = lm.cbrt_near_np(X_FLOWS, G_FLOWS)
    assert ok.all()
    check("cbrt_near(b, sqrt r), 3 Halley", c, ref)
    root, ok = reference.cbrt_pos(X_FLOWS)
    assert ok.all()
    check("flows.cbrt_pos(b)", root, ref)


def test_cbrt_guess_and_wide_range(extended):
    """cbrt_guess is flows.cbrt_pos's start (to 2e-10) within 3.2 %; with it two Halley steps
    (as cbrt_pos) or three reach < 1 ulp on 1e-225..1e230."""
    g = lm.cbrt_guess_np(CBRT_WIDE)
    pos_guess = ((CBRT_WIDE.view(np.int64) // 3) + lm.CBRT_MAGIC).view(np.float64)
    assert np.abs(g / pos_guess - 1.0).max() < 2e-10
    ratio = (g.astype(LD) ** 3 / CBRT_WIDE).astype(float)
    assert 0.9 < ratio.min() < 0.92 and 1.08 < ratio.max() < 1.1
    ref = np.cbrt(CBRT_WIDE.astype(LD))
    for halley in (2, 3):
        c, ok = lm.cbrt_near_np(CBRT_WIDE, g, halley)
        assert ok.all()
        check(f"cbrt_near(x, cbrt_guess), {halley} Halley", c, ref)


@pytest.mark.parametrize("halley,lo,hi", [(3, lm.CBRT_GUESS_LO, lm.CBRT_GUESS_HI), (2, 0.72, 1.4)])
def test_cbrt_near_flag(extended, halley, lo, hi):
    """ok is sound (ok => < 1 ulp) for any guess, holds over [lo, hi] of guess^3/x, and is 0 for far-off guesses."""
    x = 10.0 ** RNG.uniform(-100, 100, 2_000)
    ref = np.cbrt(x.astype(LD))
    seen_ok = seen_bad = 0
    for t in np.concatenate([np.geomspace(1e-6, 1e6, 121), [lo, hi]]):
        c, ok = lm.cbrt_near_np(x, np.cbrt(x * t), halley)
        err = ulp_error(c, ref)
        assert np.all(err[ok] < 1.0), t  # sound
        if lo <= t <= hi:
            assert ok.all(), t
        seen_ok += ok.sum()
        seen_bad += (~ok).sum()
    assert seen_ok > 0 and seen_bad > 0
    c, ok = lm.cbrt_near_np(x, np.cbrt(x * 1e3), halley)
    assert not ok.any()
    c, ok = lm.cbrt_near_np(x, np.cbrt(x * 1e-3), halley)
    assert not ok.any()


def test_cbrt_near_flag_is_sound_everywhere(extended):
    """Over all magnitudes (overflow of c (c^3 + 2x) above ~1e230, underflow below ~1e-230) and
    guesses off by up to 10^+-2 in the cube: whenever ok = 1 the root is within 1 ulp."""
    x = 10.0 ** RNG.uniform(-307, 308, 200_000)
    g = lm.cbrt_guess_np(x) * 10.0 ** RNG.uniform(-2 / 3, 2 / 3, x.size)
    ref = np.cbrt(x.astype(LD))
    for halley in (2, 3):
        c, ok = lm.cbrt_near_np(x, g, halley)
        assert 0.05 < ok.mean() < 0.95
        assert np.all(ulp_error(c[ok], ref[ok]) < 1.0)


def test_cbrt_near_bad_inputs():
    x = np.array([0.0, -8.0, -1e-5, np.inf, np.nan, 8.0, 8.0, 1e232, 1e-250])
    g = np.array([1.0, 2.0, 0.1, 1.0, 1.0, 0.0, np.nan, 1e77, 1e-83])
    c, ok = lm.cbrt_near_np(x, g)
    assert not ok.any()  # x <= 0, inf, NaN, guess 0 or NaN, overflow / underflow of c (c^3 + 2x) all flagged
    assert c[1] == -2.0  # Halley finds the real root of a negative x, but ok stays 0 (c < 0)
    c, ok = lm.cbrt_near_np(np.array([8.0, 1.0, 27.0, 1e-225, 1e230]),
                            np.array([2.0, 1.0, 3.0, 1e-75, 1e230 ** (1 / 3)]))
    assert ok.all() and c[:3].tolist() == [2.0, 1.0, 3.0]


@pytest.mark.parametrize("name", list(LOG_SETS))
def test_log_ulp(extended, name):
    x = LOG_SETS[name]
    x = x[x != 1.0]  # log 1 = 0 has no ulp; tested exactly below
    check("log " + name, lm.log_pos_np(x), np.log(x.astype(LD)))


def test_log_special_values():
    y = lm.log_pos_np(np.array([1.0, 0.0, -0.0, np.inf, -1.0, -np.inf, np.nan, 2.0, 0.5]))
    assert bits(y[0]) == bits(0.0) and y[1] == y[2] == -np.inf and y[3] == np.inf
    assert np.isnan(y[4:7]).all()
    assert y[7] == np.log(2.0) and y[8] == -np.log(2.0)
    k = np.arange(-1074, 1024)
    x = powers_of_two(k)
    assert bits(x[0]) == 1 and x[52] == 2.0 ** -1022 and x[-1] == 2.0 ** 1023 and np.all(np.diff(bits(x)) > 0)
    assert np.array_equal(lm.log_pos_np(x), k * lm.LN2_HI + k * lm.LN2_LO)  # k ln2 as fdlibm's two parts


# ---------------------------------------------------------------------------------------------
# Taichi kernels: scalar and W lanes, bit for bit against the NumPy twins

_KERNELS = {}


def _kernel(W):
    """One kernel per lane count (0 = scalar): sin, cos, cbrt_near root, ok, log, cbrt_guess."""
    if W in _KERNELS:
        return _KERNELS[W]
    V = ti.types.vector(max(W, 1), ti.f64)

    if W == 0:
        @ti.kernel
        def k(x: ti.types.ndarray(), g: ti.types.ndarray(), out: ti.types.ndarray()):
            for j in range(x.shape[0]):
                s, c = lm.sin_cos(x[j])
                r, ok = lm.cbrt_near(x[j], g[j])
                out[0, j] = s
                out[1, j] = c
                out[2, j] = r
                out[3, j] = ti.cast(ok, ti.f64)
                out[4, j] = lm.log_pos(x[j])
                out[5, j] = lm.cbrt_guess(ti.abs(x[j]))
    else:
        @ti.kernel
        def k(x: ti.types.ndarray(), g: ti.types.ndarray(), out: ti.types.ndarray()):
            for j in range(x.shape[0] // W):
                v = V(0.0)
                gv = V(0.0)
                for lane in ti.static(range(W)):
                    v[lane] = x[j * W + lane]
                    gv[lane] = g[j * W + lane]
                s, c = lm.sin_cos(v)
                r, ok = lm.cbrt_near(v, gv)
                lg = lm.log_pos(v)
                cg = lm.cbrt_guess(ti.abs(v))
                okf = ti.cast(ok, ti.f64)
                for lane in ti.static(range(W)):
                    i = j * W + lane
                    out[0, i] = s[lane]
                    out[1, i] = c[lane]
                    out[2, i] = r[lane]
                    out[3, i] = okf[lane]
                    out[4, i] = lg[lane]
                    out[5, i] = cg[lane]
    _KERNELS[W] = k
    return k


def _twin(x, g):
    s, c = lm.sin_cos_np(x)
    r, ok = lm.cbrt_near_np(x, g)
    return np.stack([s, c, r, ok.astype(np.float64), lm.log_pos_np(x), lm.cbrt_guess_np(np.abs(x))])


def _inputs(n_each):
    parts = [v[:n_each] for v in SIN_SETS.values()] + [v[:n_each] for v in LOG_SETS.values()]
    parts += [X_FLOWS[:n_each], CBRT_WIDE[:n_each],
              np.array([0.0, -0.0, np.inf, -np.inf, np.nan, -1.0, 5e-324, 1e-310, np.pi, np.pi / 2, 1e232])]
    x = np.concatenate(parts)
    g = np.cbrt(np.abs(x)) * RNG.uniform(0.7, 1.3, x.size)  # guesses near and off
    g[-x.size // 4:] = RNG.uniform(0.1, 10.0, x.size // 4)
    pad = (-x.size) % 8
    return np.concatenate([x, np.full(pad, 0.5)]), np.concatenate([g, np.full(pad, 0.8)])


X_BITS, G_BITS = _inputs(6_000)


def _run(W):
    out = np.zeros((6, X_BITS.size))
    _kernel(W)(X_BITS, G_BITS, out)
    return out


def test_scalar_kernel_matches_numpy_twin_bit_for_bit():
    got, want = _run(0), _twin(X_BITS, G_BITS)
    assert np.isnan(want[0]).any() and (want[3] == 0).any() and (want[3] == 1).any()  # specials are in
    for row in range(6):
        assert np.array_equal(bits(got[row]), bits(want[row])), row


@pytest.mark.parametrize("W", [1, 2, 4, 8])
def test_lane_kernels_match_numpy_twin_bit_for_bit(W):
    got, want = _run(W), _twin(X_BITS, G_BITS)
    for row in range(6):
        assert np.array_equal(bits(got[row]), bits(want[row])), (W, row)


@ti.kernel
def _mul_add(a: ti.types.ndarray(), b: ti.types.ndarray(), c: ti.types.ndarray(), out: ti.types.ndarray()):
    for i in range(a.shape[0]):
        out[i] = a[i] * b[i] + c[i]


def test_no_fma_contraction():
    """fast_math=False: a*b + c is two roundings in the kernels, as in NumPy (a fused multiply-add,
    one rounding of the exact a*b + c, would differ on most of these inputs: the twins rely on this)."""
    a, b = RNG.standard_normal(2_000), RNG.standard_normal(2_000)
    c = -(a * b) * (1.0 + RNG.uniform(-1e-3, 1e-3, a.size))  # cancellation: an FMA would show
    out = np.zeros_like(a)
    _mul_add(a, b, c, out)
    fused = np.array([float(Fraction(u) * Fraction(v) + Fraction(w)) for u, v, w in zip(a, b, c)])
    assert np.mean(fused != a * b + c) > 0.5
    assert np.array_equal(bits(out), bits(a * b + c))
