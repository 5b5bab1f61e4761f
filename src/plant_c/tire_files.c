/* Loaders of the fitted tyre files (NN weights, Burckhardt coefficients): a TOML subset,
 * `key = number | "string" | [numbers or strings, one level of nested arrays]`, `#` comments,
 * as co_sim/tire writes them (see tire.h). */
#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "tire.h"

#define TF_MAX_BYTES (1 << 18) /* a 3 x 16 network is about 30 kB */
#define TF_MAX_KEYS 48
#define TF_MAX_NUMS 2048
#define TF_KEY_LEN 32
#define TF_STR_LEN 64

typedef struct {
    char key[TF_KEY_LEN];
    int line;
    int is_str; /* a plain string value */
    char str[TF_STR_LEN];
    int start, count; /* numbers in TfDoc.num */
    int rows;         /* inner arrays (0: a number or a flat array) */
    int nstr;         /* strings inside the array */
} TfEntry;

typedef struct {
    const char *path;
    const char *p; /* cursor */
    int line;
    TfEntry e[TF_MAX_KEYS];
    int n;
    double num[TF_MAX_NUMS];
    int nnum;
    char *err;
    size_t errlen;
} TfDoc;

static int tf_fail(TfDoc *d, int line, const char *fmt, ...)
{
    va_list ap;
    int k;
    if (!d->err || d->errlen == 0) return -1;
    k = snprintf(d->err, d->errlen, "%s:%d: ", d->path, line);
    if (k < 0 || (size_t)k >= d->errlen) return -1;
    va_start(ap, fmt);
    vsnprintf(d->err + k, d->errlen - (size_t)k, fmt, ap);
    va_end(ap);
    return -1;
}

/* spaces, tabs, CR; with nl also newlines and comments (inside arrays) */
static void tf_skip(TfDoc *d, int nl)
{
    for (;;) {
        const char c = *d->p;
        if (c == ' ' || c == '\t' || c == '\r')
            d->p++;
        else if (c == '#') {
            while (*d->p && *d->p != '\n') d->p++;
        } else if (nl && c == '\n') {
            d->p++;
            d->line++;
        } else
            return;
    }
}

static int tf_string(TfDoc *d, char *out, size_t n)
{
    size_t k = 0;
    d->p++; /* opening quote */
    while (*d->p && *d->p != '"' && *d->p != '\n') {
        if (*d->p == '\\') return tf_fail(d, d->line, "escape sequences in strings are not supported");
        if (k + 1 < n) out[k++] = *d->p;
        d->p++;
    }
    if (*d->p != '"') return tf_fail(d, d->line, "unterminated string");
    d->p++;
    out[k] = '\0';
    return 0;
}

static int tf_number(TfDoc *d, TfEntry *e)
{
    char *end;
    double x;
    errno = 0;
    x = strtod(d->p, &end);
    if (end == d->p) return tf_fail(d, d->line, "key %s: expected a number, a \"string\" or an array", e->key);
    if (!isfinite(x)) return tf_fail(d, d->line, "key %s: value is not a finite number", e->key);
    if (d->nnum >= TF_MAX_NUMS) return tf_fail(d, d->line, "more than %d numbers in the file", TF_MAX_NUMS);
    d->num[d->nnum++] = x;
    e->count++;
    d->p = end;
    return 0;
}

static int tf_array(TfDoc *d, TfEntry *e, int depth)
{
    d->p++; /* '[' */
    for (;;) {
        tf_skip(d, 1);
        if (*d->p == ']') {
            d->p++;
            return 0;
        }
        if (*d->p == '[') {
            if (depth >= 1) return tf_fail(d, d->line, "key %s: arrays nest at most two deep", e->key);
            if (tf_array(d, e, depth + 1) != 0) return -1;
            e->rows++;
        } else if (*d->p == '"') {
            char tmp[TF_STR_LEN];
            if (tf_string(d, tmp, sizeof tmp) != 0) return -1;
            e->nstr++;
        } else if (tf_number(d, e) != 0) {
            return -1;
        }
        tf_skip(d, 1);
        if (*d->p == ',') {
            d->p++;
            continue;
        }
        if (*d->p == ']') {
            d->p++;
            return 0;
        }
        return tf_fail(d, d->line, "key %s: expected ',' or ']' in the array", e->key);
    }
}

static int tf_parse(TfDoc *d, const char *text)
{
    d->p = text;
    d->line = 1;
    for (;;) {
        TfEntry *e;
        size_t k = 0;
        int i;
        tf_skip(d, 1);
        if (!*d->p) return 0;
        if (d->n >= TF_MAX_KEYS) return tf_fail(d, d->line, "more than %d keys", TF_MAX_KEYS);
        e = &d->e[d->n];
        memset(e, 0, sizeof *e);
        e->line = d->line;
        e->start = d->nnum;
        while ((*d->p >= 'A' && *d->p <= 'Z') || (*d->p >= 'a' && *d->p <= 'z') || (*d->p >= '0' && *d->p <= '9') ||
               *d->p == '_' || *d->p == '-') {
            if (k + 1 >= sizeof e->key) return tf_fail(d, d->line, "key longer than %d characters", TF_KEY_LEN - 1);
            e->key[k++] = *d->p++;
        }
        e->key[k] = '\0';
        if (k == 0)
            return tf_fail(d, d->line, "expected 'key = value' (tables and other TOML forms are not used here)");
        for (i = 0; i < d->n; i++)
            if (strcmp(d->e[i].key, e->key) == 0)
                return tf_fail(d, d->line, "key %s: duplicate (first given on line %d)", e->key, d->e[i].line);
        tf_skip(d, 0);
        if (*d->p != '=') return tf_fail(d, d->line, "key %s: expected '='", e->key);
        d->p++;
        tf_skip(d, 0);
        if (*d->p == '"') {
            if (tf_string(d, e->str, sizeof e->str) != 0) return -1;
            e->is_str = 1;
        } else if (*d->p == '[') {
            if (tf_array(d, e, 0) != 0) return -1;
        } else if (tf_number(d, e) != 0) {
            return -1;
        }
        tf_skip(d, 0);
        if (*d->p && *d->p != '\n') return tf_fail(d, d->line, "key %s: unexpected text after the value", e->key);
        d->n++;
    }
}

/* Reads the file into memory (NUL bytes and oversized files refused) and parses it. */
static int tf_load(TfDoc *d, const char *path, char *err, size_t errlen)
{
    FILE *f;
    char *buf;
    size_t n;
    int rc;
    memset(d, 0, sizeof *d);
    d->path = path;
    d->err = err;
    d->errlen = errlen;
    if (!path || !*path) return tf_fail(d, 0, "empty file name");
    f = fopen(path, "rb");
    if (!f) return tf_fail(d, 0, "cannot open: %s", strerror(errno));
    buf = (char *)malloc(TF_MAX_BYTES + 1);
    if (!buf) {
        fclose(f);
        return tf_fail(d, 0, "out of memory");
    }
    n = fread(buf, 1, TF_MAX_BYTES + 1, f);
    if (ferror(f)) {
        free(buf);
        fclose(f);
        return tf_fail(d, 0, "read error");
    }
    fclose(f);
    if (n > TF_MAX_BYTES) {
        free(buf);
        return tf_fail(d, 0, "larger than %d bytes: not a tyre fit file", TF_MAX_BYTES);
    }
    buf[n] = '\0';
    if (strlen(buf) != n) {
        free(buf);
        return tf_fail(d, 0, "holds NUL bytes: not a text file");
    }
    rc = tf_parse(d, buf);
    free(buf);
    return rc;
}

static const TfEntry *tf_get(const TfDoc *d, const char *key)
{
    int i;
    for (i = 0; i < d->n; i++)
        if (strcmp(d->e[i].key, key) == 0) return &d->e[i];
    return NULL;
}

/* exactly `count` numbers under key (rows inner arrays when rows >= 0) into out */
static int tf_numbers(TfDoc *d, const char *key, int count, int rows, double *out)
{
    const TfEntry *e = tf_get(d, key);
    int i;
    if (!e) return tf_fail(d, d->line, "missing key %s", key);
    if (e->is_str || e->nstr) return tf_fail(d, e->line, "key %s: expected numbers, got a string", key);
    if (e->count != count || (rows >= 0 && e->rows != rows))
        return tf_fail(d, e->line, "key %s: %d numbers%s, expected %d%s", key, e->count,
                       rows >= 0 && e->rows != rows ? " in a different number of rows" : "", count,
                       rows > 0 ? " (one row per unit)" : "");
    for (i = 0; i < count; i++) out[i] = d->num[e->start + i];
    return 0;
}

static int tf_format(TfDoc *d, const char *fmt, const char *what)
{
    const TfEntry *e = tf_get(d, "format");
    double v;
    if (!e || !e->is_str || strcmp(e->str, fmt) != 0)
        return tf_fail(d, e ? e->line : 1, "format '%s', expected '%s' (%s, written by python -m co_sim tire fit)",
                       e && e->is_str ? e->str : "missing", fmt, what);
    if (tf_numbers(d, "version", 1, 0, &v) != 0) return -1;
    if (v != 1.0) return tf_fail(d, tf_get(d, "version")->line, "version %g: this plant reads version 1", v);
    return 0;
}

int tire_load_nn(const char *path, TireModel *t, char *err, size_t errlen)
{
    TfDoc *d = (TfDoc *)malloc(sizeof(TfDoc));
    TireNN nn;
    double layers[TIRE_NN_MAXL + 1];
    const TfEntry *e;
    int l, i, rc = -1;
    char key[16];
    if (!d) {
        snprintf(err, errlen, "%s: out of memory", path ? path : "");
        return -1;
    }
    memset(&nn, 0, sizeof nn);
    if (tf_load(d, path, err, errlen) != 0 || tf_format(d, "fsabs-tire-nn", "a tyre network") != 0) goto done;
    e = tf_get(d, "activation");
    if (!e || !e->is_str || strcmp(e->str, "tanh") != 0) {
        tf_fail(d, e ? e->line : 1, "activation '%s': only \"tanh\" is supported", e && e->is_str ? e->str : "missing");
        goto done;
    }
    e = tf_get(d, "layers");
    if (!e || e->is_str || e->rows || e->count < 3 || e->count > TIRE_NN_MAXL + 1) {
        tf_fail(d, e ? e->line : 1, "key layers: expected [3, hidden..., 2] with 1 to %d hidden layers",
                TIRE_NN_MAXL - 1);
        goto done;
    }
    nn.n_layers = e->count - 1;
    for (l = 0; l <= nn.n_layers; l++) {
        layers[l] = d->num[e->start + l];
        nn.width[l] = (int)layers[l];
        if (layers[l] != (double)nn.width[l] || nn.width[l] < 1 || nn.width[l] > TIRE_NN_MAXW) {
            tf_fail(d, e->line, "key layers: %g is not a width of 1 to %d units", layers[l], TIRE_NN_MAXW);
            goto done;
        }
    }
    if (nn.width[0] != 3 || nn.width[nn.n_layers] != 2) {
        tf_fail(d, e->line,
                "key layers: %d inputs and %d outputs; this plant feeds 3 inputs (kappa, tan_alpha, dfz) "
                "and reads 2 outputs (Fx/Fz, Fy/Fz)",
                nn.width[0], nn.width[nn.n_layers]);
        goto done;
    }
    for (l = 0; l < nn.n_layers; l++) {
        snprintf(key, sizeof key, "W%d", l + 1);
        if (tf_numbers(d, key, nn.width[l + 1] * nn.width[l], nn.width[l + 1], nn.W[l]) != 0) goto done;
        snprintf(key, sizeof key, "b%d", l + 1);
        if (tf_numbers(d, key, nn.width[l + 1], 0, nn.b[l]) != 0) goto done;
    }
    if (tf_numbers(d, "x_offset", 3, 0, nn.x_off) || tf_numbers(d, "x_scale", 3, 0, nn.x_scale) ||
        tf_numbers(d, "x_lo", 3, 0, nn.x_lo) || tf_numbers(d, "x_hi", 3, 0, nn.x_hi) ||
        tf_numbers(d, "y_offset", 2, 0, nn.y_off) || tf_numbers(d, "y_scale", 2, 0, nn.y_scale) ||
        tf_numbers(d, "fnomin", 1, 0, &nn.fnomin))
        goto done;
    for (i = 0; i < 3; i++)
        if (!(nn.x_scale[i] > 0.0) || !(nn.x_hi[i] > nn.x_lo[i])) {
            tf_fail(d, tf_get(d, "x_scale")->line, "input %d: x_scale must be > 0 and x_hi > x_lo", i + 1);
            goto done;
        }
    if (!(nn.fnomin > 0.0)) {
        tf_fail(d, tf_get(d, "fnomin")->line, "key fnomin: %g must be > 0 [N]", nn.fnomin);
        goto done;
    }
    tire_nn_tabulate_peak(&nn);
    t->model = TIRE_NN;
    t->nn = nn;
    rc = 0;
done:
    free(d);
    return rc;
}

int tire_load_burckhardt_file(const char *path, TireModel *t, char *err, size_t errlen)
{
    TfDoc *d = (TfDoc *)malloc(sizeof(TfDoc));
    double c[6];
    static const char *const keys[6] = { "c1", "c2", "c3", "c4", "fnomin", "s_max" };
    int i, rc = -1;
    if (!d) {
        snprintf(err, errlen, "%s: out of memory", path ? path : "");
        return -1;
    }
    if (tf_load(d, path, err, errlen) != 0 || tf_format(d, "fsabs-tire-burckhardt", "Burckhardt coefficients") != 0)
        goto done;
    for (i = 0; i < 6; i++)
        if (tf_numbers(d, keys[i], 1, 0, &c[i]) != 0) goto done;
    if (!(c[0] > 0.0) || !(c[1] > 0.0) || !(c[2] >= 0.0) || !(c[4] > 0.0) || !(fabs(c[3]) < 10.0) ||
        !(c[5] > 0.0 && c[5] <= 1.0)) {
        tf_fail(d, tf_get(d, "c1")->line,
                "coefficients out of range: c1 > 0, c2 > 0, c3 >= 0, |c4| < 10, fnomin > 0, "
                "0 < s_max <= 1 (got %g, %g, %g, %g, %g, %g)",
                c[0], c[1], c[2], c[3], c[4], c[5]);
        goto done;
    }
    t->model = TIRE_BURCKHARDT;
    t->fitted = 1;
    t->c1 = c[0];
    t->c2 = c[1];
    t->c3 = c[2];
    t->c4 = c[3];
    t->fnomin = c[4];
    t->s_max = c[5];
    rc = 0;
done:
    free(d);
    return rc;
}
