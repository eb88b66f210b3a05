/* fditk's fast CSV log parser: the common case only (ASCII, ',' separated, one number per
 * field, '\n' or '\r\n' line ends, empty lines skipped), written straight into the final
 * arrays in one pass.  A field is a decimal number: [+-]digits[.digits][(e|E)[+-]digits].
 * Up to 19 significant digits with a small power of ten are converted exactly: up to 2^53
 * by Clinger's fast path (one correctly rounded multiplication or division of exact
 * doubles), beyond it (a %.17g value) in x87 extended precision with the cases next to a
 * rounding tie sent to strtod; anything else that is a decimal number goes to strtod, so
 * every value is the double strtod (and Python's float) gives.  Anything else (inf, nan,
 * hex, spaces, quotes, a wrong number of fields, a non-finite value) stops the parse and
 * reports the row and column: the caller then runs the careful reader, which names the
 * problem. */
#include <float.h>
#include <math.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

static const double P10[23] = {1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10,
                               1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20,
                               1e21, 1e22};

#if defined(__x86_64__) && LDBL_MANT_DIG == 64
static const long double P10L[28] = {
    1e0L, 1e1L, 1e2L, 1e3L, 1e4L, 1e5L, 1e6L, 1e7L, 1e8L, 1e9L, 1e10L, 1e11L, 1e12L, 1e13L,
    1e14L, 1e15L, 1e16L, 1e17L, 1e18L, 1e19L, 1e20L, 1e21L, 1e22L, 1e23L, 1e24L, 1e25L,
    1e26L, 1e27L};
#endif

/* Number of '\n' in b[0:len). */
long fditk_count_lines(const char *b, long len)
{
    long n = 0;
    const char *p = b, *end = b + len;
    while (p < end && (p = memchr(p, '\n', (size_t)(end - p))) != NULL) {
        n++;
        p++;
    }
    return n;
}

static inline int is_end(char c) { return c == ',' || c == '\n' || c == '\r'; }

/* Parse one field at b[p]; returns the position after it, or -1 if it is not a plain
 * decimal number with a finite value. */
static long parse_number(const char *b, long p, long len, double *out)
{
    const char *s = b + p, *c = s, *e = b + len;
    int neg = 0;
    uint64_t w = 0;
    long e10 = 0, nd, ndig;
    if (c < e && (*c == '-' || *c == '+')) {
        neg = *c == '-';
        c++;
    }
    const char *z0 = c;
    while (c < e && *c == '0')                       /* leading zeros */
        c++;
    const char *i0 = c;
    while (c < e && (unsigned)(*c - '0') < 10u)      /* integer digits (w may wrap: nd > 19
                                                        then goes to strtod) */
        w = w * 10 + (unsigned)(*c++ - '0');
    nd = c - i0;
    ndig = c - z0;
    if (c < e && *c == '.') {
        c++;
        const char *f0 = c;
        if (nd == 0)
            while (c < e && *c == '0')               /* zeros after the point, before the
                                                        first significant digit */
                c++;
        const char *f1 = c;
        while (c < e && (unsigned)(*c - '0') < 10u)
            w = w * 10 + (unsigned)(*c++ - '0');
        nd += c - f1;
        ndig += c - f0;
        e10 = -(long)(c - f0);
    }
    if (ndig == 0)
        return -1;
    if (c < e && (*c == 'e' || *c == 'E')) {
        int eneg = 0;
        long ex = 0;
        c++;
        if (c < e && (*c == '-' || *c == '+')) {
            eneg = *c == '-';
            c++;
        }
        const char *x0 = c;
        while (c < e && (unsigned)(*c - '0') < 10u) {
            if (ex < 100000)
                ex = ex * 10 + (*c - '0');
            c++;
        }
        if (c == x0)
            return -1;
        e10 += eneg ? -ex : ex;
    }
    if (c < e && !is_end(*c))
        return -1;
    double v;
    if (nd == 0) {
        v = 0.0;
    } else if (nd <= 19 && w <= (UINT64_C(1) << 53) && e10 >= -22 && e10 <= 22) {
        v = (double)w;
        v = e10 < 0 ? v / P10[-e10] : v * P10[e10];
    }
#if defined(__x86_64__) && LDBL_MANT_DIG == 64
    /* 17-19 digits (a %.17g value): the x87 extended product or quotient of exact operands
     * (w < 2^64, 10^|e| <= 10^27 exact), correctly rounded to 64 bits, then to 53.  That
     * double rounding is exact unless the 64-bit result lies within one unit of its last
     * place of a halfway point between doubles (low 11 bits 0x3ff..0x401): those few go to
     * strtod. */
    else if (nd <= 19 && e10 >= -27 && e10 <= 27) {
        long double r = (long double)w;
        r = e10 < 0 ? r / P10L[-e10] : r * P10L[e10];
        uint64_t m;
        memcpy(&m, &r, sizeof m);                    /* the 64-bit significand */
        unsigned low = (unsigned)(m & 0x7ffu);
        if (low < 0x3ffu || low > 0x401u) {
            v = (double)r;
            *out = neg ? -v : v;
            return c - b;
        }
        goto slow;
    }
#endif
    else {
#if defined(__x86_64__) && LDBL_MANT_DIG == 64
    slow:;
#endif
        char tmp[512];
        long n = c - s;
        if (n >= (long)sizeof tmp)
            return -1;
        memcpy(tmp, s, (size_t)n);
        tmp[n] = 0;
        v = strtod(tmp, NULL);     /* the sign is in the text */
        if (!isfinite(v))
            return -1;
        *out = v;
        return c - b;
    }
    *out = neg ? -v : v;
    return c - b;
}

/* Step over one field at b[p] that is not kept: the position after it when parse_number
 * would take it, else -1 (the same fields taken and refused, without converting): a plain
 * [+-]digits[.digits] of at most 300 digits is always a finite number; any other form (an
 * exponent, more digits, not a number) is left to parse_number. */
static long skip_number(const char *b, long p, long len)
{
    const char *c = b + p, *e = b + len;
    if (c < e && (*c == '-' || *c == '+'))
        c++;
    const char *d0 = c;
    while (c < e && (unsigned)(*c - '0') < 10u)
        c++;
    long nd = c - d0;
    if (c < e && *c == '.') {
        c++;
        const char *f0 = c;
        while (c < e && (unsigned)(*c - '0') < 10u)
            c++;
        nd += c - f0;
    }
    if (nd == 0)
        return -1;
    if (nd > 300 || (c < e && !is_end(*c))) {
        double v;
        return parse_number(b, p, len, &v);
    }
    return c - b;
}

/* Parse the data lines b[0:len) of a CSV with ncol columns: the value of row k, column c
 * goes to base[c][k * stride[c]]; a column with base[c] == NULL is checked as any other
 * (the same fields refused) but not converted nor stored.  Returns the number of rows, or
 * -1 with bad[0] = row (0-based data row, empty lines not counted) and bad[1] = column of
 * the first field that is not taken (bad[1] = ncol: the line has too many fields or rows
 * exceed maxrows). */
long fditk_parse_csv(const char *b, long len, long ncol, double **base, const long *stride,
                     long maxrows, long *bad)
{
    long p = 0, row = 0;
    while (p < len) {
        if (b[p] == '\n') {
            p++;
            continue;
        }
        if (b[p] == '\r' && p + 1 < len && b[p + 1] == '\n') {
            p += 2;
            continue;
        }
        if (row >= maxrows) {
            bad[0] = row;
            bad[1] = ncol;
            return -1;
        }
        for (long c = 0; c < ncol; c++) {
            double v;
            long q = base[c] ? parse_number(b, p, len, &v) : skip_number(b, p, len);
            if (q < 0) {
                bad[0] = row;
                bad[1] = c;
                return -1;
            }
            if (base[c])
                base[c][row * stride[c]] = v;
            p = q;
            if (c + 1 < ncol) {
                if (p >= len || b[p] != ',') {
                    bad[0] = row;
                    bad[1] = c + 1;
                    return -1;
                }
                p++;
            }
        }
        if (p < len) {
            if (b[p] == '\r')
                p++;
            if (p >= len || b[p] != '\n') {
                bad[0] = row;
                bad[1] = ncol;
                return -1;
            }
            p++;
        }
        row++;
    }
    return row;
}

/* One field parsed alone (for tests: the same conversion the parser uses); returns 0 on
 * success, -1 when the text is not taken. */
int fditk_parse_double(const char *b, long len, double *out)
{
    long q = parse_number(b, 0, len, out);
    return q == len ? 0 : -1;
}

/* One field stepped over as a column not kept is (for tests): 0 when it is taken. */
int fditk_skip_double(const char *b, long len)
{
    long q = skip_number(b, 0, len);
    return q == len ? 0 : -1;
}
