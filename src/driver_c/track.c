#include "track.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define LINE_MAX_CHARS 1024
#define MAX_FIELDS 32
/* plausible limits: a track is within 1000 km of its origin, a half-width under 100 m */
#define TRK_MAX_COORD 1e6
#define TRK_MAX_WIDTH 100.0

static const char *const COLS[5] = { "s_m", "x_m", "y_m", "w_left_m", "w_right_m" };

typedef struct {
    Track *t;
    const char *name;
    int closed_mode;
    int line; /* current line number (1-based) */
    int have_header;
    int col[5];  /* field index of each required column */
    int nfields; /* fields in the header */
    double s_file_prev;
    int last_data_line;
    char *err;
    size_t errlen;
} Parser;

static int fail(Parser *p, int line, const char *fmt, ...)
{
    va_list ap;
    int k;
    if (line > 0)
        k = snprintf(p->err, p->errlen, "track file '%s' line %d: ", p->name, line);
    else
        k = snprintf(p->err, p->errlen, "track file '%s': ", p->name);
    if (k < 0) k = 0;
    if ((size_t)k < p->errlen) {
        va_start(ap, fmt);
        vsnprintf(p->err + k, p->errlen - (size_t)k, fmt, ap);
        va_end(ap);
    }
    return line > 0 ? line : -1;
}

static char *trim(char *s)
{
    char *e;
    while (*s == ' ' || *s == '\t') s++;
    e = s + strlen(s);
    while (e > s && (e[-1] == ' ' || e[-1] == '\t' || e[-1] == '\r' || e[-1] == '\n')) *--e = '\0';
    return s;
}

/* Splits `line` in place at commas; returns the number of fields. */
static int split(char *line, char *fields[MAX_FIELDS + 1])
{
    int n = 0;
    char *c = line;
    fields[n++] = c;
    for (; *c; c++) {
        if (*c == ',') {
            *c = '\0';
            if (n > MAX_FIELDS) return n;
            fields[n++] = c + 1;
        }
    }
    return n;
}

static int parse_header(Parser *p, char *line)
{
    char *f[MAX_FIELDS + 1];
    int n = split(line, f), i, j;
    if (n > MAX_FIELDS) return fail(p, p->line, "header has more than %d columns", MAX_FIELDS);
    for (j = 0; j < 5; j++) p->col[j] = -1;
    for (i = 0; i < n; i++) {
        char *name = trim(f[i]);
        for (j = 0; j < 5; j++)
            if (strcmp(name, COLS[j]) == 0) p->col[j] = i;
    }
    for (j = 0; j < 5; j++)
        if (p->col[j] < 0)
            return fail(p, p->line, "header lacks column '%s' (the header must name s_m,x_m,y_m,w_left_m,w_right_m)",
                        COLS[j]);
    p->nfields = n;
    p->have_header = 1;
    return 0;
}

static int parse_data(Parser *p, char *line)
{
    char *f[MAX_FIELDS + 1];
    double v[5];
    int n = split(line, f), j;
    Track *t = p->t;
    if (n != p->nfields)
        return fail(p, p->line, "expected %d comma-separated fields as in the header, found %d", p->nfields,
                    n > MAX_FIELDS ? MAX_FIELDS : n);
    for (j = 0; j < 5; j++) {
        char *txt = trim(f[p->col[j]]), *end;
        errno = 0;
        v[j] = strtod(txt, &end);
        if (*txt == '\0' || *end != '\0') return fail(p, p->line, "column '%s': '%s' is not a number", COLS[j], txt);
        if (!isfinite(v[j]) || errno == ERANGE)
            return fail(p, p->line, "column '%s': '%s' is not a finite number", COLS[j], txt);
    }
    for (j = 0; j < 3; j++)
        if (!(fabs(v[j]) <= TRK_MAX_COORD))
            return fail(p, p->line, "column '%s': %g is beyond +-%g m", COLS[j], v[j], TRK_MAX_COORD);
    if (!(v[3] > 0.0 && v[3] <= TRK_MAX_WIDTH))
        return fail(p, p->line, "w_left_m must be > 0 m and at most %g m (got %g)", TRK_MAX_WIDTH, v[3]);
    if (!(v[4] > 0.0 && v[4] <= TRK_MAX_WIDTH))
        return fail(p, p->line, "w_right_m must be > 0 m and at most %g m (got %g)", TRK_MAX_WIDTH, v[4]);
    if (t->n > 0 && !(v[0] > p->s_file_prev))
        return fail(p, p->line, "s_m = %g does not increase (previous point has %g)", v[0], p->s_file_prev);
    if (t->n > 0 && hypot(v[1] - t->x[t->n - 1], v[2] - t->y[t->n - 1]) < 1e-6)
        return fail(p, p->line, "point (%g, %g) coincides with the previous point", v[1], v[2]);
    if (t->n >= TRK_MAX_PTS) return fail(p, p->line, "more than %d points (resample the track coarser)", TRK_MAX_PTS);
    t->s[t->n] = v[0];
    t->x[t->n] = v[1];
    t->y[t->n] = v[2];
    t->w_left[t->n] = v[3];
    t->w_right[t->n] = v[4];
    t->n++;
    p->s_file_prev = v[0];
    p->last_data_line = p->line;
    return 0;
}

static int feed_line(Parser *p, char *raw)
{
    char *line = trim(raw);
    if (*line == '\0' || *line == '#') return 0;
    return p->have_header ? parse_data(p, line) : parse_header(p, line);
}

static void parser_init(Parser *p, Track *t, const char *name, int closed_mode, char *err, size_t errlen)
{
    memset(p, 0, sizeof *p);
    p->t = t;
    p->name = name;
    p->closed_mode = closed_mode;
    p->err = err;
    p->errlen = errlen;
    t->n = 0;
    if (errlen) err[0] = '\0';
}

static int parser_end(Parser *p)
{
    Track *t = p->t;
    double gap, mean;
    if (!p->have_header)
        return fail(p, -1, "empty: expected a header line 's_m,x_m,y_m,w_left_m,w_right_m' and points");
    if (t->n >= 2 && hypot(t->x[t->n - 1] - t->x[0], t->y[t->n - 1] - t->y[0]) < 1e-6) {
        t->n--; /* closed track written with its first point repeated */
        if (p->closed_mode == TRK_AUTO) p->closed_mode = TRK_CLOSED;
    }
    if (t->n < TRK_MIN_PTS) {
        if (p->last_data_line > 0)
            return fail(p, p->last_data_line, "only %d distinct point(s) up to this last line, at least %d needed",
                        t->n, TRK_MIN_PTS);
        return fail(p, -1, "no points after the header, at least %d needed", TRK_MIN_PTS);
    }
    gap = hypot(t->x[t->n - 1] - t->x[0], t->y[t->n - 1] - t->y[0]);
    mean = 0.0;
    {
        int i;
        for (i = 1; i < t->n; i++) mean += hypot(t->x[i] - t->x[i - 1], t->y[i] - t->y[i - 1]);
        mean /= (t->n - 1);
    }
    t->closed = p->closed_mode == TRK_CLOSED ? 1 : p->closed_mode == TRK_OPEN ? 0 : (gap <= 2.5 * mean);
    track_finish(t);
    return 0;
}

int track_load(Track *t, const char *path, int closed_mode, char *err, size_t errlen)
{
    Parser p;
    char buf[LINE_MAX_CHARS];
    FILE *f;
    int r = 0;
    parser_init(&p, t, path, closed_mode, err, errlen);
    f = fopen(path, "r");
    if (!f) return fail(&p, -1, "cannot open (%s)", strerror(errno));
    for (;;) {
        /* byte by byte, not fgets: a NUL byte must be seen (a line of NULs on /dev/zero would
         * otherwise read as blank for ever) */
        size_t len = 0;
        int c = EOF, nul = 0;
        while (len + 1 < sizeof buf && (c = fgetc(f)) != EOF) {
            nul |= c == '\0';
            buf[len++] = (char)c;
            if (c == '\n') break;
        }
        buf[len] = '\0';
        if (len == 0) break;
        p.line++;
        if (nul) {
            r = fail(&p, p.line, "NUL byte (not a text file)");
            break;
        }
        if (len == sizeof buf - 1 && c != '\n' && (c = fgetc(f)) != EOF && c != '\n') {
            r = fail(&p, p.line, "line longer than %d characters", LINE_MAX_CHARS - 2);
            break;
        }
        if (p.line > 4 * TRK_MAX_PTS) {
            r = fail(&p, p.line, "more than %d lines (not a track file)", 4 * TRK_MAX_PTS);
            break;
        }
        if (p.line == 1 && len >= 3 && memcmp(buf, "\xEF\xBB\xBF", 3) == 0) memmove(buf, buf + 3, len - 2);
        if ((r = feed_line(&p, buf)) != 0) break;
    }
    if (r == 0 && ferror(f)) r = fail(&p, -1, "read error");
    fclose(f);
    return r != 0 ? r : parser_end(&p);
}

void track_finish(Track *t)
{
    int n = t->n, i;
    t->s[0] = 0.0;
    for (i = 1; i < n; i++) t->s[i] = t->s[i - 1] + hypot(t->x[i] - t->x[i - 1], t->y[i] - t->y[i - 1]);
    t->length = t->closed ? t->s[n - 1] + hypot(t->x[0] - t->x[n - 1], t->y[0] - t->y[n - 1]) : t->s[n - 1];
    for (i = 0; i < n; i++) {
        int j = i + 1;
        if (j == n) j = t->closed ? 0 : -1;
        if (j >= 0)
            t->psi[i] = atan2(t->y[j] - t->y[i], t->x[j] - t->x[i]);
        else
            t->psi[i] = t->psi[i - 1];
    }
    /* Menger curvature of the circle through each point and its neighbours. */
    for (i = 0; i < n; i++) {
        int a = i - 1, b = i + 1;
        double ax, ay, bx, by, cx, cy, la, lb, lc, cr;
        if (a < 0) a = t->closed ? n - 1 : -1;
        if (b >= n) b = t->closed ? 0 : -1;
        if (a < 0 || b < 0) continue;
        ax = t->x[i] - t->x[a];
        ay = t->y[i] - t->y[a];
        bx = t->x[b] - t->x[i];
        by = t->y[b] - t->y[i];
        cx = t->x[b] - t->x[a];
        cy = t->y[b] - t->y[a];
        la = hypot(ax, ay);
        lb = hypot(bx, by);
        lc = hypot(cx, cy);
        cr = ax * by - ay * bx;
        t->kappa[i] = (la * lb * lc > 0.0) ? 2.0 * cr / (la * lb * lc) : 0.0;
    }
    if (!t->closed) {
        t->kappa[0] = t->kappa[1];
        t->kappa[n - 1] = t->kappa[n - 2];
    }
}

double track_wrap(const Track *t, double s)
{
    if (t->closed) {
        s = fmod(s, t->length);
        if (s < 0.0) s += t->length;
        if (s >= t->length) s = 0.0;
        return s;
    }
    return s;
}

/* Segment index i with s[i] <= s < s[i+1]; for open tracks -1 / n-1 beyond the ends. */
static int find_seg(const Track *t, double s)
{
    int lo = 0, hi = t->n - 1;
    if (s < t->s[0]) return t->closed ? t->n - 1 : 0;
    if (s >= t->s[t->n - 1]) return t->closed ? t->n - 1 : t->n - 2;
    while (hi - lo > 1) {
        int mid = (lo + hi) / 2;
        if (t->s[mid] <= s)
            lo = mid;
        else
            hi = mid;
    }
    return lo;
}

static double seg_len(const Track *t, int i)
{
    int j = (i + 1) % t->n;
    return hypot(t->x[j] - t->x[i], t->y[j] - t->y[i]);
}

void track_at(const Track *t, double s, double *x, double *y, double *psi)
{
    int i, j;
    double u, len;
    s = track_wrap(t, s);
    i = find_seg(t, s);
    j = (i + 1) % t->n;
    len = seg_len(t, i);
    u = (s - t->s[i]) / len; /* beyond [0, 1] only at the ends of an open track */
    *x = t->x[i] + u * (t->x[j] - t->x[i]);
    *y = t->y[i] + u * (t->y[j] - t->y[i]);
    if (psi) *psi = t->psi[i];
}

double track_kappa_at(const Track *t, double s)
{
    int i, j;
    double u;
    s = track_wrap(t, s);
    i = find_seg(t, s);
    j = (i + 1) % t->n;
    u = (s - t->s[i]) / seg_len(t, i);
    if (u < 0.0) u = 0.0;
    if (u > 1.0) u = 1.0;
    return t->kappa[i] + u * (t->kappa[j] - t->kappa[i]);
}

int track_project(const Track *t, double px, double py, int hint, int window, double *s, double *lat)
{
    int nseg = t->closed ? t->n : t->n - 1;
    int k, kmin, kmax, best = 0;
    double best_d2 = HUGE_VAL, best_s = 0.0, best_lat = 0.0;
    if (hint < 0 || 2 * window + 1 >= nseg) {
        kmin = 0;
        kmax = nseg - 1;
        hint = 0;
    } else {
        kmin = hint - window;
        kmax = hint + window;
    }
    for (k = kmin; k <= kmax; k++) {
        int i = k, j;
        double ex, ey, len2, u, qx, qy, d2;
        if (t->closed)
            i = ((k % nseg) + nseg) % nseg;
        else if (i < 0 || i >= nseg)
            continue;
        j = (i + 1) % t->n;
        ex = t->x[j] - t->x[i];
        ey = t->y[j] - t->y[i];
        len2 = ex * ex + ey * ey;
        u = ((px - t->x[i]) * ex + (py - t->y[i]) * ey) / len2;
        /* The ends of an open track extend along their end segments. */
        if (u < 0.0 && !(!t->closed && i == 0)) u = 0.0;
        if (u > 1.0 && !(!t->closed && i == nseg - 1)) u = 1.0;
        qx = t->x[i] + u * ex;
        qy = t->y[i] + u * ey;
        d2 = (px - qx) * (px - qx) + (py - qy) * (py - qy);
        if (d2 < best_d2) {
            double len = sqrt(len2);
            best_d2 = d2;
            best = i;
            best_s = t->s[i] + u * len;
            best_lat = (ex * (py - t->y[i]) - ey * (px - t->x[i])) / len;
        }
    }
    *s = best_s;
    *lat = best_lat;
    return best;
}
