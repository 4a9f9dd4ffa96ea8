"""x^e for x in [0, 1] from polynomials, for the shading loop (the Blinn-Phong lobe, eq. 2.8).

Why not `ti.pow`: on the CPU it is a call into libm, and a loop with a call in it is not vectorized by LLVM,
so one `pow` kept the whole per-pixel shading loop scalar. Here x = 2^k · m with m in [1/√2, √2) (read from
the float's bits), ln m = 2·atanh((m − 1)/(m + 1)) by its odd series (|s| ≤ 0.172, five terms: error < 1e-8),
then 2^t = 2^⌊t⌋ · e^(f·ln 2) with f in [0, 1) by Horner to degree 8 (error < 2e-7), the integer part
added to the exponent bits. Relative error against float64 `x**e`: below 4e-6 for |e·log2 x| ≤ 20, far
under the 1/255 of an 8-bit image (tests/test_render_fastpow.py).
"""
import taichi as ti

LN2 = 0.6931471805599453
LOG2E = 1.4426950408889634


@ti.func
def pow01(x, e):
    """x^e for 0 ≤ x ≤ 1 and e ≥ 0 (0^e = 0 for e > 0, x^0 = 1); results below 2^-126 come out as 2^-126."""
    bits = ti.bit_cast(ti.max(x, 1e-30), ti.i32)
    k = (bits >> 23) - 127
    m = ti.bit_cast((bits & 0x007FFFFF) | 0x3F800000, ti.f32)          # [1, 2)
    big = m > 1.4142135
    m = ti.select(big, m * 0.5, m)
    k = k + ti.select(big, 1, 0)
    s = (m - 1.0) / (m + 1.0)
    s2 = s * s
    ln_m = 2.0 * s * (1.0 + s2 * (1.0 / 3.0 + s2 * (1.0 / 5.0 + s2 * (1.0 / 7.0 + s2 * (1.0 / 9.0)))))
    t = ti.max(e * (ti.cast(k, ti.f32) + ln_m * LOG2E), -126.0)
    n = ti.floor(t)
    z = (t - n) * LN2
    p = 1.0 + z * (1.0 + z * (1.0 / 2.0 + z * (1.0 / 6.0 + z * (1.0 / 24.0 + z * (
        1.0 / 120.0 + z * (1.0 / 720.0 + z * (1.0 / 5040.0 + z * (1.0 / 40320.0))))))))
    r = ti.bit_cast(ti.bit_cast(p, ti.i32) + (ti.cast(n, ti.i32) << 23), ti.f32)
    return ti.select(x > 0.0, r, ti.select(e > 0.0, 0.0, 1.0))
