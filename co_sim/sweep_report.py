"""report.html of a sweep: one self-contained file (inline CSS, SVG plots and a few lines of script).

Rows pair each case with ABS on against the same case with ABS off (same
scenario and grid values but `abs.enabled`), KPIs side by side; a row is marked
when ABS stops longer than plain braking, or when a case stops longer than its
previous result in results.jsonl (before the inputs changed). Failures are
listed with their errors; two dot plots compare stopping distance and adhesion
utilisation (lap time and mean speed for laps) per case and algorithm.
"""

from __future__ import annotations

import html
import io
import math
import time
from pathlib import Path
from typing import Any

from .kpi import KPI_NAMES, LAP_KPI_NAMES
from .results import atomic_write_text

WORSE_REL = 0.005          # a stopping distance counts as worse when longer by more than this fraction
BRAKE_PLOTS = (("stopping_distance_m", "stopping distance [m]"), ("adhesion_utilisation", "adhesion utilisation"))
LAP_PLOTS = (("lap_time_s", "lap time [s]"), ("mean_speed_mps", "mean speed [m/s]"))

SCRIPT = """
document.querySelectorAll('table.sortable th[data-col]').forEach(function (th) {
  th.addEventListener('click', function () {
    var table = th.closest('table'), body = table.tBodies[0], col = +th.dataset.col;
    var dir = th.dataset.dir === 'asc' ? -1 : 1;
    th.dataset.dir = dir === 1 ? 'asc' : 'desc';
    var rows = Array.prototype.slice.call(body.rows);
    rows.sort(function (a, b) {
      var x = a.cells[col].dataset.v, y = b.cells[col].dataset.v;
      var nx = parseFloat(x), ny = parseFloat(y);
      if (!isNaN(nx) && !isNaN(ny)) return dir * (nx - ny);
      if (isNaN(nx) !== isNaN(ny)) return isNaN(nx) ? 1 : -1;
      return dir * String(x).localeCompare(String(y));
    });
    rows.forEach(function (r) { body.appendChild(r); });
  });
});
document.getElementById('only-worse').addEventListener('change', function (e) {
  document.querySelectorAll('#kpi tbody tr').forEach(function (r) {
    r.hidden = e.target.checked && !r.classList.contains('worse');
  });
});
"""

STYLE = """
body{font-family:system-ui,sans-serif;margin:1.5em;color:#222}
table{border-collapse:collapse;font-size:13px;margin:0.5em 0 1.5em}
th,td{border:1px solid #ccc;padding:3px 6px;text-align:right;white-space:nowrap}
th{background:#f0f0f0;cursor:pointer} td.l,th.l{text-align:left}
tr.worse td{background:#fde8e8} td.bad{color:#b00000;font-weight:600}
td.err{text-align:left;white-space:pre-wrap;font-family:monospace;max-width:70em}
.wrap{overflow-x:auto} .plots svg{max-width:100%;height:auto}
"""


def _fmt(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "nan" if math.isnan(v) else f"{v:.4g}"
    return str(v)


def _td(v: Any, cls: str = "") -> str:
    sort = "" if v is None else (repr(float(v)) if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v))
    c = f' class="{cls}"' if cls else ""
    return f'<td{c} data-v="{html.escape(sort)}">{html.escape(_fmt(v))}</td>'


def _abs_on(rec: dict[str, Any]) -> bool | None:
    if "abs" in rec:
        return rec["abs"]
    v = (rec.get("overrides") or {}).get("abs.enabled")
    return v if isinstance(v, bool) else None


def _pairs(cases: list[Any], records: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per case without its abs.enabled: {label, on, off} records (None where missing)."""
    rows: dict[tuple, dict[str, Any]] = {}
    for c in cases:
        ov = {k: v for k, v in c.overrides.items() if k != "abs.enabled"}
        key = (c.scenario, tuple(sorted((k, str(v)) for k, v in ov.items())))
        label = " ".join([Path(c.scenario).stem, *(f"{k}={v}" for k, v in ov.items())])
        row = rows.setdefault(key, {"label": label, "on": None, "off": None, "cases": []})
        rec = records.get(c.case_id)
        row["cases"].append(c.case_id)
        if rec is None:
            continue
        side = "off" if _abs_on(rec) is False else "on"
        if row[side] is None:
            row[side] = rec
    return list(rows.values())


def _previous(hist: list[dict[str, Any]], records: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per case, the last successful record with other inputs than its latest one."""
    prev: dict[str, dict[str, Any]] = {}
    for r in hist:
        cur = records.get(r["case"])
        if cur is not None and r.get("status") == "ok" and r.get("key") != cur.get("key"):
            prev[r["case"]] = r
    return prev


def _worse(a: Any, b: Any) -> bool:
    return isinstance(a, (int, float)) and isinstance(b, (int, float)) and a > b * (1 + WORSE_REL)


def _plots(rows: list[dict[str, Any]], lap: bool) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    specs = LAP_PLOTS if lap else BRAKE_PLOTS
    shown = [r for r in rows if (r["on"] or {}).get("kpi") or (r["off"] or {}).get("kpi")]
    if not shown:
        return "<p>No finished case to plot.</p>"
    algs = sorted({str((r["on"] or {}).get("algorithm") or "ABS") for r in shown if (r["on"] or {}).get("kpi")})
    colours = dict(zip(algs, plt.rcParams["axes.prop_cycle"].by_key()["color"] * 4, strict=False))
    fig, axes = plt.subplots(1, len(specs), figsize=(11, 1.2 + 0.3 * len(shown)), sharey=True, squeeze=False)
    y = list(range(len(shown)))[::-1]
    for ax, (kpi, title) in zip(axes[0], specs, strict=True):
        seen = set()
        for yi, r in zip(y, shown, strict=True):
            for rec in [x for x in (r["on"], r["off"]) if x and x.get("kpi")]:
                v = rec["kpi"].get(kpi)
                if not isinstance(v, (int, float)) or not math.isfinite(v):
                    continue
                lab = "no ABS" if _abs_on(rec) is False else str(rec.get("algorithm") or "ABS")
                kw = {"marker": "x", "color": "black"} if lab == "no ABS" else {"marker": "o", "color": colours[lab]}
                ax.plot([v], [yi], linestyle="none", label=None if lab in seen else lab, **kw)
                seen.add(lab)
        ax.set_xlabel(title)
        ax.grid(True, axis="x", alpha=0.4)
        ax.legend(fontsize=8, loc="best")
    axes[0][0].set_yticks(y, [r["label"] for r in shown], fontsize=8)
    fig.tight_layout()
    buf = io.StringIO()
    fig.savefig(buf, format="svg")
    plt.close(fig)
    svg = buf.getvalue()
    return svg[svg.index("<svg"):]


def render(name: str, cases: list[Any], records: dict[str, dict[str, Any]], hist: list[dict[str, Any]],
           wall_s: float | None = None) -> str:
    """The report's HTML text."""
    rows = _pairs(cases, records)
    prev = _previous(hist, records)
    recs = [records[c.case_id] for c in cases if c.case_id in records]
    ok = [r for r in recs if r.get("status") == "ok"]
    failed = [r for r in recs if r.get("status") != "ok"]
    lap = any("lap_time_s" in (r.get("kpi") or {}) for r in ok)
    names = list(LAP_KPI_NAMES) if lap else list(KPI_NAMES)
    main = names[0]
    e = html.escape
    out = ['<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><link rel="icon" href="data:,">',
           f"<title>sweep {e(name)}</title><style>{STYLE}</style></head><body>",
           f"<h1>Sweep: {e(name)}</h1>",
           f"<p>{len(cases)} case(s): {len(ok)} ok, {len(failed)} failed, {len(cases) - len(recs)} without a result. "
           f"Written {time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}"
           + (f" after {wall_s:.1f} s" if wall_s is not None else "") + ".</p>"]
    if failed:
        out.append("<h2>Failures</h2><table id=\"failures\" class=\"sortable\"><thead><tr>"
                   '<th class="l" data-col="0">case</th><th data-col="1">wall [s]</th>'
                   '<th class="l" data-col="2">error</th></tr></thead><tbody>')
        for r in failed:
            out.append("<tr>" + _td(r["case"], "l") + _td(r.get("wall_s")) + _td(r.get("error", ""), "err") + "</tr>")
        out.append("</tbody></table>")
    out.append(f"<h2>KPIs, ABS on / off</h2><p>Marked rows: with ABS the {e(main)} is more than "
               f"{WORSE_REL:.1%} longer than without, or than the case's previous result (before its inputs "
               'changed). <label><input type="checkbox" id="only-worse"> only marked rows</label></p>')
    head = ['<th class="l" data-col="0" rowspan="2">case</th>', '<th class="l" data-col="1" rowspan="2">algorithm</th>',
            f'<th data-col="2" rowspan="2">{e(main)}<br>previous</th>']
    sub = []
    col = 3
    for k in names:
        head.append(f'<th colspan="2">{e(k)}</th>')
        sub += [f'<th data-col="{col}">ABS</th>', f'<th data-col="{col + 1}">no ABS</th>']
        col += 2
    out.append('<div class="wrap"><table id="kpi" class="sortable"><thead><tr>' + "".join(head) + "</tr><tr>"
               + "".join(sub) + "</tr></thead><tbody>")
    for r in rows:
        on, off = r["on"] or {}, r["off"] or {}
        kon, koff = on.get("kpi") or {}, off.get("kpi") or {}
        p = prev.get(on.get("case", "")) or prev.get(off.get("case", ""))
        p_main = (p or {}).get("kpi", {}).get(main)
        cur_main = (kon if p is not None and p.get("case") == on.get("case") else koff).get(main)
        worse_abs = _worse(kon.get(main), koff.get(main))
        worse_prev = _worse(cur_main, p_main)
        cls = ' class="worse"' if worse_abs or worse_prev else ""
        cells = [_td(r["label"], "l"), _td(on.get("algorithm") if on else None, "l"),
                 _td(p_main, "bad" if worse_prev else "")]
        for k in names:
            for rec, kp in ((on, kon), (off, koff)):
                v = kp.get(k)
                bad = k == main and rec is on and worse_abs
                cells.append(_td("failed" if rec.get("status") == "failed" and k == main else v, "bad" if bad else ""))
        out.append(f"<tr{cls}>" + "".join(cells) + "</tr>")
    out.append("</tbody></table></div>")
    out.append('<h2>Comparison</h2><div class="plots">' + _plots(rows, lap) + "</div>")
    out.append(f"<script>{SCRIPT}</script></body></html>\n")
    return "\n".join(out)


def write_report(out_dir: Path, sf: Any, records: dict[str, dict[str, Any]], hist: list[dict[str, Any]],
                 wall_s: float | None = None) -> Path:
    path = Path(out_dir) / "report.html"
    atomic_write_text(path, render(sf.name, sf.cases, records, hist, wall_s))
    return path
