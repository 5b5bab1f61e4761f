/* The TYDEX .tir reader (MF 5.2 / PAC2002 / MF 6.1 / MF 6.2 property files) into MfCoeffs: sections,
 * keys and units checked, every error naming the file, the line and the key (see tire.h). */
#include "tire.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* ------------------------------------------------------------------ .tir reader */

enum { SEC_MODEL, SEC_DIMENSION, SEC_VERTICAL, SEC_SCALING, SEC_LONG, SEC_LAT, SEC_UNITS, SEC_N };

static const char *const section_names[SEC_N] = {
    "MODEL", "DIMENSION", "VERTICAL", "SCALING_COEFFICIENTS", "LONGITUDINAL_COEFFICIENTS", "LATERAL_COEFFICIENTS",
    "UNITS",
};
static const int section_required[SEC_N] = { 1, 0, 1, 0, 1, 1, 0 };

/* Text keys that decide the format and the units (not coefficients). */
enum { S_FORMAT, S_LENGTH, S_FORCE, S_ANGLE, S_TIME, S_N };
static const struct {
    int sec;
    const char *key;
} str_keys[S_N] = {
    { SEC_MODEL, "PROPERTY_FILE_FORMAT" },
    { SEC_UNITS, "LENGTH" },
    { SEC_UNITS, "FORCE" },
    { SEC_UNITS, "ANGLE" },
    { SEC_UNITS, "TIME" },
};
#define TIR_STR_LEN 64

#define TIR_SUPPORTED                                                                   \
    "supported: MF 5.2 / PAC2002 (FITTYP 6 or 21, or PROPERTY_FILE_FORMAT 'PAC2002'), " \
    "MF 6.1 (FITTYP 61), MF 6.2 (FITTYP 62)"

const char *tire_tir_format_name(double fittyp)
{
    if (fittyp == 6.0 || fittyp == 21.0) return "MF 5.2 / PAC2002";
    if (fittyp == 61.0) return "MF 6.1";
    if (fittyp == 62.0) return "MF 6.2";
    return "unknown";
}

enum { K_NUM = 0, K_REQ = 1, K_SIDE = 2 };

typedef struct {
    int sec;
    const char *key;
    size_t off;
    int flags;
} KeyDef;

#define KD(sec, name, flags)                        \
    {                                               \
        sec, #name, offsetof(MfCoeffs, name), flags \
    }

static const KeyDef key_table[] = {
    KD(SEC_MODEL, FITTYP, K_NUM),
    KD(SEC_MODEL, TYRESIDE, K_SIDE),
    KD(SEC_MODEL, LONGVL, K_NUM),
    KD(SEC_MODEL, VXLOW, K_NUM),
    KD(SEC_DIMENSION, UNLOADED_RADIUS, K_NUM),
    KD(SEC_VERTICAL, FNOMIN, K_REQ),
    KD(SEC_SCALING, LFZO, K_NUM),
    KD(SEC_SCALING, LCX, K_NUM),
    KD(SEC_SCALING, LMUX, K_NUM),
    KD(SEC_SCALING, LEX, K_NUM),
    KD(SEC_SCALING, LKX, K_NUM),
    KD(SEC_SCALING, LHX, K_NUM),
    KD(SEC_SCALING, LVX, K_NUM),
    KD(SEC_SCALING, LCY, K_NUM),
    KD(SEC_SCALING, LMUY, K_NUM),
    KD(SEC_SCALING, LEY, K_NUM),
    KD(SEC_SCALING, LKY, K_NUM),
    KD(SEC_SCALING, LHY, K_NUM),
    KD(SEC_SCALING, LVY, K_NUM),
    KD(SEC_SCALING, LXAL, K_NUM),
    KD(SEC_SCALING, LYKA, K_NUM),
    KD(SEC_SCALING, LVYKA, K_NUM),
    KD(SEC_LONG, PCX1, K_REQ),
    KD(SEC_LONG, PDX1, K_REQ),
    KD(SEC_LONG, PDX2, K_NUM),
    KD(SEC_LONG, PEX1, K_NUM),
    KD(SEC_LONG, PEX2, K_NUM),
    KD(SEC_LONG, PEX3, K_NUM),
    KD(SEC_LONG, PEX4, K_NUM),
    KD(SEC_LONG, PKX1, K_REQ),
    KD(SEC_LONG, PKX2, K_NUM),
    KD(SEC_LONG, PKX3, K_NUM),
    KD(SEC_LONG, PHX1, K_NUM),
    KD(SEC_LONG, PHX2, K_NUM),
    KD(SEC_LONG, PVX1, K_NUM),
    KD(SEC_LONG, PVX2, K_NUM),
    KD(SEC_LONG, RBX1, K_NUM),
    KD(SEC_LONG, RBX2, K_NUM),
    KD(SEC_LONG, RCX1, K_NUM),
    KD(SEC_LONG, REX1, K_NUM),
    KD(SEC_LONG, REX2, K_NUM),
    KD(SEC_LONG, RHX1, K_NUM),
    KD(SEC_LAT, PCY1, K_REQ),
    KD(SEC_LAT, PDY1, K_REQ),
    KD(SEC_LAT, PDY2, K_NUM),
    KD(SEC_LAT, PEY1, K_NUM),
    KD(SEC_LAT, PEY2, K_NUM),
    KD(SEC_LAT, PEY3, K_NUM),
    KD(SEC_LAT, PKY1, K_REQ),
    KD(SEC_LAT, PKY2, K_REQ),
    KD(SEC_LAT, PKY4, K_NUM),
    KD(SEC_LAT, PHY1, K_NUM),
    KD(SEC_LAT, PHY2, K_NUM),
    KD(SEC_LAT, PVY1, K_NUM),
    KD(SEC_LAT, PVY2, K_NUM),
    KD(SEC_LAT, RBY1, K_NUM),
    KD(SEC_LAT, RBY2, K_NUM),
    KD(SEC_LAT, RBY3, K_NUM),
    KD(SEC_LAT, RCY1, K_NUM),
    KD(SEC_LAT, REY1, K_NUM),
    KD(SEC_LAT, REY2, K_NUM),
    KD(SEC_LAT, RHY1, K_NUM),
    KD(SEC_LAT, RHY2, K_NUM),
    KD(SEC_LAT, RVY1, K_NUM),
    KD(SEC_LAT, RVY2, K_NUM),
    KD(SEC_LAT, RVY4, K_NUM),
    KD(SEC_LAT, RVY5, K_NUM),
    KD(SEC_LAT, RVY6, K_NUM),
};
#define N_KEYS (sizeof key_table / sizeof key_table[0])

#define TIR_LINE_MAX 1024

static void set_err(char *err, size_t errlen, const char *fmt, ...)
{
    va_list ap;
    if (!err || errlen == 0) return;
    va_start(ap, fmt);
    vsnprintf(err, errlen, fmt, ap);
    va_end(ap);
}

static int upper(int c) { return (c >= 'a' && c <= 'z') ? c - 'a' + 'A' : c; }

static int same_name(const char *a, const char *b)
{
    while (*a && *b && upper((unsigned char)*a) == upper((unsigned char)*b)) a++, b++;
    return *a == '\0' && *b == '\0';
}

static int is_space(int c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' || c == '\v'; }

static char *trim(char *s)
{
    char *e;
    while (is_space((unsigned char)*s)) s++;
    e = s + strlen(s);
    while (e > s && is_space((unsigned char)e[-1])) *--e = '\0';
    return s;
}

/* Strip one pair of surrounding single quotes. */
static char *unquote(char *s)
{
    size_t n = strlen(s);
    if (n >= 2 && s[0] == '\'' && s[n - 1] == '\'') {
        s[n - 1] = '\0';
        return trim(s + 1);
    }
    return s;
}

/* Finite number, whole string; Fortran 'D' exponents are accepted. */
static int parse_number(const char *s, double *out)
{
    char buf[128];
    char *end;
    size_t i, n = strlen(s);
    if (n == 0 || n >= sizeof buf) return -1;
    for (i = 0; i <= n; i++) buf[i] = (s[i] == 'D' || s[i] == 'd') ? 'e' : s[i];
    errno = 0;
    *out = strtod(buf, &end);
    if (end == buf || *end != '\0' || !isfinite(*out)) return -1;
    return 0;
}

/* Cut the line at a '$' or '!' comment outside quotes; returns 1 if a comment was found. */
static int strip_comment(char *s)
{
    int q = 0;
    for (; *s; s++) {
        if (*s == '\'')
            q = !q;
        else if (!q && (*s == '$' || *s == '!')) {
            *s = '\0';
            return 1;
        }
    }
    return 0;
}

/* Plausible range of a coefficient, so that a typo such as PDX1 = 1e300 is refused rather
 * than simulated; generous enough for any published MF 6.1 fit. */
static void plausible_range(const char *key, double *lo, double *hi)
{
    static const struct {
        const char *key;
        double lo, hi;
    } r[] = {
        { "FNOMIN", 10.0, 1e5 }, { "LONGVL", 0.1, 200.0 }, { "VXLOW", 0.0, 50.0 }, { "UNLOADED_RADIUS", 0.0, 5.0 },
        { "PCX1", 0.1, 10.0 },   { "PCY1", 0.1, 10.0 },    { "PDX1", 0.01, 10.0 }, { "PDY1", -10.0, 10.0 },
        { "PKX1", -1e3, 1e3 },   { "PKY1", -1e3, 1e3 },
    };
    size_t i;
    for (i = 0; i < sizeof r / sizeof r[0]; i++)
        if (same_name(key, r[i].key)) {
            *lo = r[i].lo;
            *hi = r[i].hi;
            return;
        }
    if (upper((unsigned char)key[0]) == 'L') { /* scaling factors */
        *lo = 0.0;
        *hi = 100.0;
        return;
    }
    *lo = -1e4;
    *hi = 1e4;
}

#define TIR_MAX_LINES 100000
#define TIR_LINE_DROP_MAX 100000

/* One line into buf (NUL-terminated, newline kept); 0 at end of file. Byte by byte so that a
 * NUL byte is seen (fgets hides it, and a line of NULs on /dev/zero read as blank loops for
 * ever): *has_nul is 1 for a NUL byte, 2 for a line that does not end. */
static int read_line(FILE *f, char *buf, size_t size, int *truncated, int *has_nul)
{
    int c;
    size_t n = 0, dropped = 0;
    *truncated = *has_nul = 0;
    while ((c = fgetc(f)) != EOF) {
        if (c == '\0') {
            *has_nul = 1;
            break;
        }
        if (n + 1 < size)
            buf[n++] = (char)c;
        else if (++dropped > TIR_LINE_DROP_MAX)
            break; /* a device that never ends the line */
        else
            *truncated = 1;
        if (c == '\n') break;
    }
    buf[n] = '\0';
    if (dropped > TIR_LINE_DROP_MAX) *has_nul = 2;
    return n > 0 || *truncated || *has_nul;
}

static const char *required_keys_of(int sec)
{
    switch (sec) {
    case SEC_MODEL: return "FITTYP or PROPERTY_FILE_FORMAT";
    case SEC_VERTICAL: return "FNOMIN";
    case SEC_LONG: return "PCX1, PDX1, PKX1";
    case SEC_LAT: return "PCY1, PDY1, PKY1, PKY2 (and PKY4 for MF 6.x)";
    default: return "";
    }
}

static int key_line_of(const int *key_line, size_t off)
{
    size_t i;
    for (i = 0; i < N_KEYS; i++)
        if (key_table[i].off == off) return key_line[i];
    return 0;
}

/* The format from FITTYP, else from PROPERTY_FILE_FORMAT; PKY4 as the format defines it. */
static int tir_format(const char *path, MfCoeffs *mf, int fittyp_line, int pky4_line, int lat_line, const char *pff,
                      int pff_line, char *err, size_t errlen)
{
    double ft = mf->FITTYP;
    if (!fittyp_line) {
        if (same_name(pff, "PAC2002"))
            ft = 6.0;
        else if (same_name(pff, "MF_61"))
            ft = 61.0;
        else if (same_name(pff, "MF_62"))
            ft = 62.0;
        else if (pff_line && !same_name(pff, "USER")) {
            set_err(err, errlen, "%s:%d: format '%s' (PROPERTY_FILE_FORMAT) is not supported; " TIR_SUPPORTED, path,
                    pff_line, pff);
            return -1;
        } else {
            set_err(err, errlen,
                    "%s: missing required key FITTYP in section [MODEL] (no PROPERTY_FILE_FORMAT "
                    "naming the format either); " TIR_SUPPORTED,
                    path);
            return -1;
        }
    } else if (strcmp(tire_tir_format_name(ft), "unknown") == 0) {
        set_err(err, errlen, "%s:%d: key FITTYP: %g%s%s%s is not supported; " TIR_SUPPORTED, path, fittyp_line, ft,
                pff_line ? " (PROPERTY_FILE_FORMAT '" : "", pff_line ? pff : "", pff_line ? "')" : "");
        return -1;
    }
    mf->FITTYP = ft;
    if (ft < 61.0) {
        mf->PKY4 = 2.0; /* MF 5.x / PAC2002: Kya = PKY1 Fz0 sin(2 atan(Fz / (PKY2 Fz0))) */
    } else if (!pky4_line) {
        set_err(err, errlen,
                "%s:%d: missing required key PKY4 in section [LATERAL_COEFFICIENTS] (starting here; "
                "%s needs it)",
                path, lat_line, tire_tir_format_name(ft));
        return -1;
    }
    return 0;
}

typedef struct {
    const char *name;
    double f;
} UnitDef;

static int unit_factor(const char *path, const char *key, const char *v, int line, const UnitDef *u,
                       const char *allowed, double *f, char *err, size_t errlen)
{
    if (!line) {
        *f = 1.0;
        return 0;
    } /* not given: SI */
    for (; u->name; u++)
        if (same_name(v, u->name)) {
            *f = u->f;
            return 0;
        }
    set_err(err, errlen, "%s:%d: key %s: unit '%s' is not supported; allowed: %s", path, line, key, v, allowed);
    return -1;
}

/* [UNITS] as tools write them: lengths, forces and times to SI; coefficients are dimensionless. */
static int tir_units(const char *path, MfCoeffs *mf, const char (*v)[TIR_STR_LEN], const int *line, char *err,
                     size_t errlen)
{
    static const UnitDef len[] = { { "meter", 1.0 },       { "metre", 1.0 },       { "m", 1.0 },
                                   { "mm", 1e-3 },         { "millimeter", 1e-3 }, { "cm", 1e-2 },
                                   { "centimeter", 1e-2 }, { "inch", 0.0254 },     { "in", 0.0254 },
                                   { "foot", 0.3048 },     { "ft", 0.3048 },       { NULL, 0.0 } };
    static const UnitDef force[] = { { "newton", 1.0 },
                                     { "n", 1.0 },
                                     { "kn", 1e3 },
                                     { "kilonewton", 1e3 },
                                     { "lbf", 4.4482216152605 },
                                     { "pound_force", 4.4482216152605 },
                                     { NULL, 0.0 } };
    static const UnitDef time[] = { { "second", 1.0 },       { "s", 1.0 },   { "sec", 1.0 },
                                    { "millisecond", 1e-3 }, { "ms", 1e-3 }, { NULL, 0.0 } };
    static const UnitDef angle[] = { { "radians", 1.0 }, { "radian", 1.0 }, { "rad", 1.0 }, { NULL, 0.0 } };
    double fl, ff, ft, fa;
    if (unit_factor(path, "LENGTH", v[S_LENGTH], line[S_LENGTH], len, "meter, mm, cm, inch, foot", &fl, err, errlen) ||
        unit_factor(path, "FORCE", v[S_FORCE], line[S_FORCE], force, "newton, kN, lbf", &ff, err, errlen) ||
        unit_factor(path, "TIME", v[S_TIME], line[S_TIME], time, "second, millisecond", &ft, err, errlen) ||
        unit_factor(path, "ANGLE", v[S_ANGLE], line[S_ANGLE], angle,
                    "radians (the Magic Formula coefficients of angles are per radian)", &fa, err, errlen))
        return -1;
    mf->FNOMIN *= ff;
    mf->UNLOADED_RADIUS *= fl;
    mf->LONGVL *= fl / ft;
    mf->VXLOW *= fl / ft;
    return 0;
}

/* A .tir file being read: where each section and key was found (line numbers, 0 = not given). */
typedef struct {
    const char *path;
    int lineno, sec; /* current line, current section (-1: one the model does not use) */
    int sec_line[SEC_N];
    int key_line[N_KEYS];
    char str_val[S_N][TIR_STR_LEN];
    int str_line[S_N];
    MfCoeffs mf;
} TirRead;

/* The value of a numeric or LEFT/RIGHT key into r->mf. */
static int tir_value(TirRead *r, const KeyDef *kd, char *val, char *err, size_t errlen)
{
    char *v = unquote(val);
    double x;
    if (kd->flags & K_SIDE) {
        if (same_name(v, "LEFT"))
            x = TIRE_SIDE_LEFT;
        else if (same_name(v, "RIGHT"))
            x = TIRE_SIDE_RIGHT;
        else {
            set_err(err, errlen, "%s:%d: key %s: '%s' is not LEFT or RIGHT", r->path, r->lineno, kd->key, v);
            return -1;
        }
    } else {
        if (parse_number(v, &x) != 0) {
            set_err(err, errlen, "%s:%d: key %s: '%s' is not a number", r->path, r->lineno, kd->key, v);
            return -1;
        }
        if ((kd->off == offsetof(MfCoeffs, FNOMIN) || kd->off == offsetof(MfCoeffs, LFZO)) && !(x > 0.0)) {
            set_err(err, errlen, "%s:%d: key %s: %g must be > 0", r->path, r->lineno, kd->key, x);
            return -1;
        }
    }
    *(double *)((char *)&r->mf + kd->off) = x; /* plausibility checked in SI units at the end */
    return 0;
}

/* One trimmed, non-empty line: a section header or KEY = value. */
static int tir_line(TirRead *r, char *s, char *err, size_t errlen)
{
    char *eq, *key, *val;
    int i, ki;
    if (*s == '[') {
        char *close = strchr(s, ']');
        if (!close) {
            set_err(err, errlen, "%s:%d: malformed section header '%s' (expected [NAME])", r->path, r->lineno, s);
            return -1;
        }
        *close = '\0';
        s = trim(s + 1);
        r->sec = -1;
        for (i = 0; i < SEC_N; i++)
            if (same_name(s, section_names[i])) r->sec = i;
        if (r->sec >= 0 && r->sec_line[r->sec] == 0) r->sec_line[r->sec] = r->lineno;
        return 0;
    }
    if (r->sec < 0) return 0; /* sections the model does not use */
    eq = strchr(s, '=');
    if (!eq) {
        set_err(err, errlen, "%s:%d: in [%s]: expected 'KEY = value', got '%s'", r->path, r->lineno,
                section_names[r->sec], s);
        return -1;
    }
    *eq = '\0';
    key = trim(s);
    val = trim(eq + 1);
    for (ki = 0; ki < S_N; ki++)
        if (str_keys[ki].sec == r->sec && same_name(key, str_keys[ki].key)) {
            snprintf(r->str_val[ki], TIR_STR_LEN, "%s", unquote(val));
            r->str_line[ki] = r->lineno;
            return 0;
        }
    for (ki = 0; ki < (int)N_KEYS; ki++)
        if (key_table[ki].sec == r->sec && same_name(key, key_table[ki].key)) break;
    if (ki == (int)N_KEYS) return 0; /* a key the model does not use */
    if (r->key_line[ki]) {
        set_err(err, errlen, "%s:%d: key %s: duplicate (first given on line %d)", r->path, r->lineno, key_table[ki].key,
                r->key_line[ki]);
        return -1;
    }
    r->key_line[ki] = r->lineno;
    return tir_value(r, &key_table[ki], val, err, errlen);
}

/* After the last line: required sections and keys, the format, units to SI, plausible ranges. */
static int tir_complete(TirRead *r, char *err, size_t errlen)
{
    int i;
    for (i = 0; i < SEC_N; i++)
        if (section_required[i] && r->sec_line[i] == 0) {
            set_err(err, errlen, "%s:%d: missing section [%s] (end of file reached; it must hold %s)", r->path,
                    r->lineno, section_names[i], required_keys_of(i));
            return -1;
        }
    for (i = 0; i < (int)N_KEYS; i++)
        if ((key_table[i].flags & K_REQ) && r->key_line[i] == 0) {
            set_err(err, errlen, "%s:%d: missing required key %s in section [%s] (starting here)", r->path,
                    r->sec_line[key_table[i].sec], key_table[i].key, section_names[key_table[i].sec]);
            return -1;
        }
    if (tir_format(r->path, &r->mf, key_line_of(r->key_line, offsetof(MfCoeffs, FITTYP)),
                   key_line_of(r->key_line, offsetof(MfCoeffs, PKY4)), r->sec_line[SEC_LAT], r->str_val[S_FORMAT],
                   r->str_line[S_FORMAT], err, errlen) != 0 ||
        tir_units(r->path, &r->mf, (const char(*)[TIR_STR_LEN])r->str_val, r->str_line, err, errlen) != 0)
        return -1;
    for (i = 0; i < (int)N_KEYS; i++) {
        const double x = *(const double *)((const char *)&r->mf + key_table[i].off);
        double lo, hi;
        if (!r->key_line[i] || (key_table[i].flags & K_SIDE)) continue;
        plausible_range(key_table[i].key, &lo, &hi);
        if (!(x >= lo && x <= hi)) {
            set_err(err, errlen, "%s:%d: key %s: %g is outside the plausible range [%g, %g] (SI units)", r->path,
                    r->key_line[i], key_table[i].key, x, lo, hi);
            return -1;
        }
    }
    return 0;
}

int tire_load_tir(const char *path, MfCoeffs *mf_out, char *err, size_t errlen)
{
    FILE *f;
    char line[TIR_LINE_MAX];
    TirRead r;
    int rc = 0;

    if (!path || !*path) {
        set_err(err, errlen, "tyre file: empty path (a TYDEX .tir file, MF 6.1, is required)");
        return -1;
    }
    f = fopen(path, "r");
    if (!f) {
        set_err(err, errlen, "%s: cannot open tyre file: %s", path, strerror(errno));
        return -1;
    }
    memset(&r, 0, sizeof r);
    r.path = path;
    r.sec = -1;
    tire_mf_defaults(&r.mf);
    while (rc == 0) {
        int truncated, has_nul, had_comment;
        char *s;
        if (!read_line(f, line, sizeof line, &truncated, &has_nul)) break;
        r.lineno++;
        if (has_nul || r.lineno > TIR_MAX_LINES) {
            set_err(err, errlen, "%s:%d: %s (not a text .tir file)", path, r.lineno,
                    has_nul == 1 ? "NUL byte"
                    : has_nul    ? "line without end"
                                 : "too many lines");
            rc = -1;
            break;
        }
        s = line;
        if (r.lineno == 1 && (unsigned char)s[0] == 0xEF && (unsigned char)s[1] == 0xBB && (unsigned char)s[2] == 0xBF)
            s += 3;
        had_comment = strip_comment(s);
        if (truncated && !had_comment) {
            set_err(err, errlen, "%s:%d: line longer than %d characters", path, r.lineno, TIR_LINE_MAX - 2);
            rc = -1;
            break;
        }
        s = trim(s);
        if (*s != '\0') rc = tir_line(&r, s, err, errlen);
    }
    if (rc == 0 && ferror(f)) {
        set_err(err, errlen, "%s:%d: read error: %s", path, r.lineno, strerror(errno));
        rc = -1;
    }
    fclose(f);
    if (rc != 0 || tir_complete(&r, err, errlen) != 0) return -1;
    *mf_out = r.mf;
    return 0;
}
