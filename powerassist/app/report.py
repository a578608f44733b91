"""Collect every study's ``results.json`` into ``REPORT.md`` and ``report.html``.

The report only reads ``DIR/*/results.json`` and the figures beside them, so a new study joins
it without any change here.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

from powerassist import __version__
from powerassist.core.results import COMPARISONS, verdict


def _fmt(x, digits: int = 6) -> str:
    if x is None:
        return ""
    if isinstance(x, bool):
        return str(x)
    if isinstance(x, int | float):
        return f"{x:.{digits}g}"
    if isinstance(x, list):
        if len(x) > 8:
            return f"[{len(x)} values]"
        return "[" + ", ".join(_fmt(v, 4) for v in x) + "]"
    return str(x)


def _tolerance(check: dict) -> str:
    cmp = check["comparison"]
    tol = check.get("tolerance")
    return {
        "abs": f"± {_fmt(tol, 3)}",
        "rel": f"± {_fmt(tol, 3)} rel.",
        "lt": "<",
        "le": "≤",
        "ge": "≥",
        "increasing": "increasing",
        "equal": "=",
        "report": "reported",
    }[cmp]


def load_all(out_dir: Path) -> list[dict]:
    """Every ``results.json`` under ``out_dir`` (one level down), sorted by study name."""
    found = []
    for path in sorted(Path(out_dir).glob("*/results.json")):
        data = json.loads(path.read_text())
        data["_dir"] = path.parent.name
        found.append(data)
    return found


def rows(data: dict) -> list[dict]:
    """One row per checked metric: document vs reproduced, tolerance, verdict, source."""
    out = []
    for name, check in data.get("checks", {}).items():
        value = data["metrics"].get(name)
        out.append(
            {
                "metric": name,
                "document": check.get("document"),
                "reproduced": value,
                "tolerance": _tolerance(check),
                "verdict": verdict(value, check),
                "source": check.get("source", ""),
                "note": check.get("note", ""),
            }
        )
    return out


def write_report(out_dir: Path) -> tuple[Path, Path]:
    """Write ``REPORT.md`` and ``report.html`` into ``out_dir``; return both paths."""
    out_dir = Path(out_dir)
    studies = load_all(out_dir)
    if not studies:
        raise FileNotFoundError(
            f"no study results under {out_dir}/*/results.json; run `powerassist run all --out {out_dir}` first"
        )
    md = [
        f"# powerassist report\n\npowerassist {__version__}. One table per study: the documents' "
        "value against the reproduced one, with the tolerance and the verdict.\n"
    ]
    total = {"pass": 0, "fail": 0, "n/a": 0}
    body = []
    for data in studies:
        rs = rows(data)
        for r in rs:
            total[r["verdict"]] += 1
        body.append(f"\n## {data['study']}: {data.get('title', '')}\n")
        body.append(f"commit `{data.get('commit', '?')}`, version {data.get('version', '?')}\n")
        body.append("| metric | document | reproduced | tolerance | verdict | source | note |")
        body.append("|---|---|---|---|---|---|---|")
        for r in rs:
            mark = {"pass": "✅ pass", "fail": "❌ fail", "n/a": "n/a"}[r["verdict"]]
            body.append(
                f"| `{r['metric']}` | {_fmt(r['document'])} | {_fmt(r['reproduced'])} | "
                f"{r['tolerance']} | {mark} | {r['source']} | {r['note']} |"
            )
        if data.get("notes"):
            body.append("\n**Notes**\n")
            body += [f"- {n}" for n in data["notes"]]
        if data.get("figures"):
            body.append("\n**Figures**\n")
            body += [f"![{f}]({data['_dir']}/{f})" for f in data["figures"]]
    md.append(
        f"**{total['pass']} pass, {total['fail']} fail, {total['n/a']} reported without verdict** "
        f"over {len(studies)} studies.\n"
    )
    md += body
    md.append("\n## Comparisons\n")
    md += [f"- `{k}`: {v}" for k, v in COMPARISONS.items()]
    md_path = out_dir / "REPORT.md"
    md_path.write_text("\n".join(md) + "\n")

    h = [
        "<!doctype html><html><head><meta charset='utf-8'><title>powerassist report</title>",
        "<style>body{font-family:sans-serif;max-width:1400px;margin:auto;padding:1em}"
        "table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #ccc;padding:3px 6px}"
        ".pass{background:#e6f6e6}.fail{background:#fbe3e3}img{max-width:100%;margin:8px 0}"
        "code{font-size:12px}</style></head><body>",
        "<h1>powerassist report</h1>",
        f"<p>powerassist {html.escape(__version__)}: <b>{total['pass']} pass, {total['fail']} fail, "
        f"{total['n/a']} reported</b> over {len(studies)} studies.</p>",
    ]
    for data in studies:
        h.append(f"<h2>{html.escape(data['study'])}: {html.escape(data.get('title', ''))}</h2>")
        h.append(f"<p>commit <code>{html.escape(str(data.get('commit', '?')))}</code></p>")
        h.append(
            "<table><tr><th>metric</th><th>document</th><th>reproduced</th><th>tolerance</th>"
            "<th>verdict</th><th>source</th><th>note</th></tr>"
        )
        for r in rows(data):
            h.append(
                f"<tr class='{'pass' if r['verdict'] == 'pass' else 'fail' if r['verdict'] == 'fail' else ''}'>"
                + "".join(
                    f"<td>{html.escape(str(c))}</td>"
                    for c in (
                        r["metric"],
                        _fmt(r["document"]),
                        _fmt(r["reproduced"]),
                        r["tolerance"],
                        r["verdict"],
                        r["source"],
                        r["note"],
                    )
                )
                + "</tr>"
            )
        h.append("</table>")
        if data.get("notes"):
            h.append(
                "<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in data["notes"]) + "</ul>"
            )
        for f in data.get("figures", []):
            h.append(
                f"<div><img src='{html.escape(data['_dir'])}/{html.escape(f)}' alt='{html.escape(f)}'></div>"
            )
    h.append("</body></html>")
    html_path = out_dir / "report.html"
    html_path.write_text("\n".join(h) + "\n")
    return md_path, html_path
