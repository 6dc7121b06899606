/* Exact CSV formatting of recorded columns (dmeda_ctrl.fmu.csvwrite).
 *
 * Doubles are written with their shortest decimal digits that read back as the same double
 * (of those, the closest): what Python's repr writes, laid out as repr lays it out ("0.25",
 * "-0.0", "1e-05", "1.5e+16"), so a correctly rounding reader (Python's float, NumPy,
 * strtod) gets every bit back.  The digits come from Grisu3 (F. Loitsch, "Printing
 * floating-point numbers quickly and accurately with integers", PLDI 2010, as in Google's
 * double-conversion), which proves them shortest and closest for all but about 0.5 % of
 * values; those take the C library's correctly rounded 15, 16 or 17 digits, the first that
 * read back.  The cached powers of ten (CP_F, CP_E) come from csvfmt_pow10.h, which
 * dmeda_ctrl.fmu.csvwrite generates with exact integer arithmetic.
 *
 * dmeda_csv_rows formats nrows x ncols values (column-major input, one pointer and byte
 * stride per column; kind 0 = float64, 1 = int64) as comma-separated rows ending in '\n'.
 * It returns the bytes written, or -1 at the first non-finite double (its index
 * row * ncols + col in *bad), or -2 when the scratch allocation fails.  The caller provides
 * MAX_CELL (32) bytes per value and 64 more (digits are copied in fixed 24-byte blocks).
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "csvfmt_pow10.h"

typedef struct {
    uint64_t f;
    int e;
} diyfp;

static const uint32_t P10_32[10] = {1u,      10u,      100u,      1000u,      10000u,
                                    100000u, 1000000u, 10000000u, 100000000u, 1000000000u};

static diyfp mul(diyfp x, diyfp y) {
    unsigned __int128 p = (unsigned __int128)x.f * y.f;
    uint64_t h = (uint64_t)(p >> 64), l = (uint64_t)p;
    diyfp r;
    r.f = h + (l >> 63); /* rounded (h <= 2^64 - 2: no overflow) */
    r.e = x.e + y.e + 64;
    return r;
}

static diyfp normalize(diyfp x) {
    int s = __builtin_clzll(x.f);
    x.f <<= s;
    x.e -= s;
    return x;
}

static const char DIGITS2[201] = "00010203040506070809101112131415161718192021222324252627282930313233343536373839"
                                 "40414243444546474849505152535455565758596061626364656667686970717273747576777879"
                                 "8081828384858687888990919293949596979899";

static int count_digits32(uint32_t n) {
    int t = ((32 - __builtin_clz(n | 1)) * 1233) >> 12; /* floor(log10(2) bits), maybe one low */
    return t - (n < P10_32[t]) + 1;
}

/* Exactly eight digits of v < 10^8 (leading zeros kept) into buf[0..7]. */
static void write_u32_fixed8(char *buf, uint32_t v) {
    uint32_t hi = v / 10000, lo = v - 10000 * hi;
    uint32_t a = hi / 100, b = hi - 100 * a, c = lo / 100, d = lo - 100 * c;
    memcpy(buf, DIGITS2 + 2 * a, 2);
    memcpy(buf + 2, DIGITS2 + 2 * b, 2);
    memcpy(buf + 4, DIGITS2 + 2 * c, 2);
    memcpy(buf + 6, DIGITS2 + 2 * d, 2);
}

/* The n decimal digits of v into buf[0..n-1], two at a time. */
static void write_u32(char *buf, uint32_t v, int n) {
    char *p = buf + n;
    while (v >= 100) {
        uint32_t q = v / 100;
        p -= 2;
        memcpy(p, DIGITS2 + 2 * (v - 100 * q), 2);
        v = q;
    }
    if (v >= 10) {
        p -= 2;
        memcpy(p, DIGITS2 + 2 * v, 2);
    } else {
        *--p = (char)('0' + v);
    }
}

/* Grisu3's last step (double-conversion's RoundWeed): moves the last digit towards w while
   that stays inside the interval, and says whether the digits are then provably the
   shortest, closest ones (1) or whether the error of the 64-bit arithmetic leaves it open (0). */
static int round_weed(char *buf, int len, uint64_t dist_high_w, uint64_t unsafe, uint64_t rest,
                      uint64_t ten_kappa, uint64_t unit) {
    uint64_t small = dist_high_w - unit, big = dist_high_w + unit;
    while (rest < small && unsafe - rest >= ten_kappa &&
           (rest + ten_kappa < small || small - rest >= rest + ten_kappa - small)) {
        buf[len - 1]--;
        rest += ten_kappa;
    }
    if (rest < big && unsafe - rest >= ten_kappa &&
        (rest + ten_kappa < big || big - rest > rest + ten_kappa - big))
        return 0;
    return 2 * unit <= rest && rest <= unsafe - 4 * unit;
}

static uint32_t next_digit(uint32_t *p1, int kappa) {
    uint32_t d;
    switch (kappa) { /* constant divisors: multiplications, not divisions */
    case 10: d = *p1 / 1000000000u; *p1 %= 1000000000u; break;
    case 9: d = *p1 / 100000000u; *p1 %= 100000000u; break;
    case 8: d = *p1 / 10000000u; *p1 %= 10000000u; break;
    case 7: d = *p1 / 1000000u; *p1 %= 1000000u; break;
    case 6: d = *p1 / 100000u; *p1 %= 100000u; break;
    case 5: d = *p1 / 10000u; *p1 %= 10000u; break;
    case 4: d = *p1 / 1000u; *p1 %= 1000u; break;
    case 3: d = *p1 / 100u; *p1 %= 100u; break;
    case 2: d = *p1 / 10u; *p1 %= 10u; break;
    default: d = *p1; *p1 = 0; break;
    }
    return d;
}

/* m fractional digits at once (m = 8: 10^m = 100000000) where none of them can end the digits:
   with D = floor(p2 10^m / one) and R = p2 10^m mod one, the remainder after j of them times
   10^(m-j) is (D mod 10^(m-j)) one + R >= R, so R >= unsafe 10^m means no remainder falls
   below its unsafe 10^j (the digit loop would not stop). Returns D, or -1 (not safe). */
static long block(uint64_t *p2, uint64_t *unsafe, uint64_t *unit, uint64_t pow10m, int shift) {
    unsigned __int128 um = (unsigned __int128)*unsafe * pow10m;
    unsigned __int128 q = (unsigned __int128)*p2 * pow10m;
    uint64_t rem = (uint64_t)q & ((1ull << shift) - 1);
    if ((unsigned __int128)rem < um) return -1;
    *p2 = rem;
    *unsafe = (uint64_t)um; /* <= rem < one */
    *unit *= pow10m;
    return (long)(q >> shift);
}

/* Grisu3's digits (double-conversion's DigitGen, shortest mode) of the scaled value w between
   the scaled boundaries low and high (one exponent): 1 if they are provably the shortest,
   closest digits; *K += the exponent of the last digit. */
static int digit_gen(diyfp low, diyfp w, diyfp high, char *buf, int *len_out, int *K) {
    uint64_t unit = 1;
    const uint64_t too_high = high.f + unit, unsafe0 = too_high - (low.f - unit);
    uint64_t unsafe = unsafe0;
    const int shift = -w.e;
    const uint64_t one = 1ull << shift, mask = one - 1;
    uint32_t p1 = (uint32_t)(too_high >> shift);
    uint64_t p2 = too_high & mask;
    int kappa = count_digits32(p1), len = 0;
    if (p2 >= unsafe) { /* no stop within the integer part (rest >= p2): its digits at once */
        len = kappa;
        write_u32(buf, p1, len);
        kappa = 0;
    }
    while (kappa > 0) {
        buf[len++] = (char)('0' + next_digit(&p1, kappa));
        kappa--;
        uint64_t rest = ((uint64_t)p1 << shift) + p2;
        if (rest < unsafe) {
            *len_out = len;
            *K += kappa;
            return round_weed(buf, len, too_high - w.f, unsafe, rest, (uint64_t)P10_32[kappa] << shift,
                              unit);
        }
    }
    long d;
    while (len + 8 <= 24 && (d = block(&p2, &unsafe, &unit, 100000000u, shift)) >= 0) {
        write_u32_fixed8(buf + len, (uint32_t)d);
        len += 8;
        kappa -= 8;
    }
    if (len + 4 <= 24 && (d = block(&p2, &unsafe, &unit, 10000u, shift)) >= 0) {
        memcpy(buf + len, DIGITS2 + 2 * (d / 100), 2);
        memcpy(buf + len + 2, DIGITS2 + 2 * (d % 100), 2);
        len += 4;
        kappa -= 4;
    }
    for (;;) {
        p2 *= 10;
        unit *= 10;
        unsafe *= 10;
        buf[len++] = (char)('0' + (p2 >> shift));
        p2 &= mask;
        kappa--;
        if (p2 < unsafe) {
            *len_out = len;
            *K += kappa;
            return round_weed(buf, len, (too_high - w.f) * unit, unsafe, p2, one, unit);
        }
    }
}

/* The shortest digits that read back as v > 0 (the closest of them): the C library's
   correctly rounded p digits for the first p that reads back (the closest p-digit decimal
   reads back if any does). A normal v starts at p = 15: a decimal of at most 15 digits
   within half an ulp (< 1.2e-16 v) of it is its correctly rounded 15 digits, zeros dropped;
   a subnormal, with fewer bits, starts at p = 1. For the values Grisu3 leaves open. */
static int digits_by_printf(double v, char *buf, int *K) {
    char s[48];
    int len = 0, p;
    for (p = v < 2.2250738585072014e-308 ? 1 : 15; p <= 17; p++) {
        snprintf(s, sizeof s, "%.*e", p - 1, v);
        if (p == 17 || strtod(s, NULL) == v) break;
    }
    const char *q = s;
    for (; *q && *q != 'e' && *q != 'E'; q++) /* any decimal point the locale writes */
        if (*q >= '0' && *q <= '9') buf[len++] = *q;
    int x = atoi(q + 1);
    while (len > 1 && buf[len - 1] == '0') len--;
    *K = x - len + 1;
    return len;
}

/* Digits and decimal exponent (value = digits 10^K) of a finite, nonzero |value|. */
static int shortest_digits(uint64_t bits, char *buf, int *K) {
    int be = (int)((bits >> 52) & 0x7FF), len = 0;
    uint64_t sig = bits & 0xFFFFFFFFFFFFFull;
    diyfp v;
    v.f = be ? sig | (1ull << 52) : sig;
    v.e = be ? be - 1075 : -1074;
    diyfp pl = {(v.f << 1) + 1, v.e - 1};
    pl = normalize(pl);
    diyfp mi;
    if (sig == 0 && be > 1) { /* the lower neighbour is closer */
        mi.f = (v.f << 2) - 1;
        mi.e = v.e - 2;
    } else {
        mi.f = (v.f << 1) - 1;
        mi.e = v.e - 1;
    }
    mi.f <<= mi.e - pl.e;
    mi.e = pl.e;
    /* the cached power for pl.e: k = ceil((-61 - e) log10(2)) + 347, in integers (the same k as
       the double expression of the original for every |-61 - e| <= 1200) */
    int k = -((-(-61 - pl.e) * 78913) >> 18) + 347;
    unsigned index = (unsigned)((k >> 3) + 1);
    *K = -(-348 + (int)(index << 3));
    diyfp c = {CP_F[index], CP_E[index]};
    diyfp w = mul(normalize(v), c), wp = mul(pl, c), wm = mul(mi, c);
    if (digit_gen(wm, w, wp, buf, &len, K)) return len;
    double d;
    memcpy(&d, &bits, 8);
    return digits_by_printf(d, buf, K);
}

static char *write_exponent(char *p, int x) {
    *p++ = 'e';
    *p++ = x < 0 ? '-' : '+';
    if (x < 0) x = -x;
    if (x >= 100) {
        *p++ = (char)('0' + x / 100);
        x %= 100;
    }
    *p++ = (char)('0' + x / 10);
    *p++ = (char)('0' + x % 10);
    return p;
}

/* A finite double as Python's repr lays it out. */
static char *write_double(char *p, uint64_t bits) {
    char buf[48];
    int K, len, x, i;
    if (bits >> 63) *p++ = '-';
    if ((bits << 1) == 0) {
        memcpy(p, "0.0", 3);
        return p + 3;
    }
    len = shortest_digits(bits & ~(1ull << 63), buf, &K);
    x = len + K - 1; /* decimal exponent of the first digit */
    if (x < -4 || x >= 16) {
        *p++ = buf[0];
        if (len > 1) {
            *p++ = '.';
            memcpy(p, buf + 1, 24); /* fixed size: inlined; the cell has the room */
            p += len - 1;
        }
        return write_exponent(p, x);
    }
    if (x < 0) {
        *p++ = '0';
        *p++ = '.';
        for (i = 0; i < -x - 1; i++) *p++ = '0';
        memcpy(p, buf, 24);
        return p + len;
    }
    if (len <= x + 1) {
        memcpy(p, buf, 24);
        p += len;
        for (i = len; i <= x; i++) *p++ = '0';
        memcpy(p, ".0", 2);
        return p + 2;
    }
    memcpy(p, buf, 24);
    p += x + 1;
    *p++ = '.';
    memcpy(p, buf + x + 1, 24);
    return p + len - x - 1;
}

static char *write_int(char *p, int64_t v) {
    char buf[24];
    int n = 0;
    uint64_t u = v < 0 ? (uint64_t)0 - (uint64_t)v : (uint64_t)v;
    if (v < 0) *p++ = '-';
    do {
        buf[n++] = (char)('0' + u % 10);
        u /= 10;
    } while (u);
    while (n) *p++ = buf[--n];
    return p;
}

typedef struct {
    uint64_t bits;
    const char *text;
    long len;
} last_cell;

long dmeda_csv_rows(int ncols, long nrows, const char *const *cols, const long *strides,
                    const int *kinds, char *out, long *bad) {
    char *p = out;
    last_cell *last = calloc((size_t)(ncols > 0 ? ncols : 1), sizeof(last_cell));
    if (!last) return -2;
    for (long r = 0; r < nrows; r++) {
        for (int c = 0; c < ncols; c++) {
            if (c) *p++ = ',';
            const char *cell = cols[c] + r * strides[c];
            uint64_t bits;
            memcpy(&bits, cell, 8);
            if (kinds[c]) {
                int64_t iv;
                memcpy(&iv, cell, 8);
                p = write_int(p, iv);
                continue;
            }
            if ((bits & 0x7FF0000000000000ull) == 0x7FF0000000000000ull) {
                *bad = r * ncols + c;
                free(last);
                return -1;
            }
            if (r && last[c].bits == bits) { /* a held value: the same text again */
                memcpy(p, last[c].text, (size_t)last[c].len);
                last[c].text = p;
                p += last[c].len;
                continue;
            }
            char *start = p;
            p = write_double(p, bits);
            last[c].bits = bits;
            last[c].text = start;
            last[c].len = (long)(p - start);
        }
        *p++ = '\n';
    }
    free(last);
    return (long)(p - out);
}
