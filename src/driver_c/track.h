/* Track centre line with widths, read from a CSV file, and the geometric
 * queries the driver needs (projection of a point, interpolation at a station).
 *
 * File format: a header line naming the columns s_m, x_m, y_m, w_left_m,
 * w_right_m (any order, extra columns ignored), then one point per line.
 * Blank lines and lines starting with '#' are skipped. A closed track does not
 * repeat its first point; if it does (last point == first), the repeat is
 * dropped. Stations are recomputed from the points (chord lengths) so that
 * projection and interpolation agree; the s_m column must only increase.
 */
#ifndef DRIVER_TRACK_H
#define DRIVER_TRACK_H

#include <stddef.h>

#define TRK_MAX_PTS 4096
#define TRK_MIN_PTS 4
#define TRK_ERRLEN 1200

enum { TRK_AUTO = 0, TRK_CLOSED = 1, TRK_OPEN = 2 };

typedef struct {
    int n;                 /* number of points */
    int closed;            /* 1: segment n-1 -> 0 exists */
    double length;         /* closed: lap length incl. the closing segment; open: s[n-1] */
    double s[TRK_MAX_PTS]; /* station of each point [m] */
    double x[TRK_MAX_PTS], y[TRK_MAX_PTS];
    double w_left[TRK_MAX_PTS], w_right[TRK_MAX_PTS];
    double psi[TRK_MAX_PTS];   /* heading of the segment leaving the point [rad] */
    double kappa[TRK_MAX_PTS]; /* signed curvature, + = left (circle through neighbours) [1/m] */
} Track;

/* Reads and checks the track file at `path`. closed_mode: TRK_AUTO (closed when
 * the end gap is at most 2.5 times the mean spacing), TRK_CLOSED or TRK_OPEN.
 * Returns 0 on success, else the offending line number (or -1 for file-level
 * errors) and writes "track file '<path>' line N: reason" to err. */
int track_load(Track *t, const char *path, int closed_mode, char *err, size_t errlen);

/* Derived geometry (stations, headings, curvature); called by track_load. */
void track_finish(Track *t);

/* Wraps a station into [0, length) for closed tracks, clamps for open ones. */
double track_wrap(const Track *t, double s);

/* Point, heading and widths at station s (linear between points). */
void track_at(const Track *t, double s, double *x, double *y, double *psi);
double track_kappa_at(const Track *t, double s);

/* Projection of (px, py) on the centre line. Searches segments within `window`
 * of segment `hint` (all when hint < 0). Returns the segment index and writes
 * the station, the signed lateral offset (+ = left of the centre line) and the
 * fraction along the segment. */
int track_project(const Track *t, double px, double py, int hint, int window, double *s, double *lat);

#endif
