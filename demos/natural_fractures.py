"""The Section 4.1.6 study of the paper (Figs. 19-21): natural fractures at a cavity.

    python demos/natural_fractures.py [--out results/natural_fractures] [--workers 2] [--max-steps N]

The runs are those of ``demos/natural_fractures.toml`` (the one-winged base case with one
frictional NF near the cavity: at ±π/4, touching the cavity or 0.1 m off it), run by
``dolfrac.study`` in parallel processes (an interrupted study resumes). The figures:

- Figs. 20-21: the HF paths of cases (a), (b) and (c), (d) over the base path
  (``fig20_nf_pi_4_paths.png``, ``fig21_nf_minus_pi_4_paths.png``) and their injection
  pressures (``..._pressure.png``);
- ``nf_contact.png``: along each NF at the last step, the tangential jump g_T (slip, mm)
  and the contact state (open / stick / slip) of each face facet;

``study.csv`` (path metrics per run) and ``natural_fractures.json``: per case, the HF's
largest deflection, the NF's length open / stuck / slipping, its largest slip, and the
HF–NF decisions of ``junctions.csv`` (cross or arrest, μ against μ_c).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import dolfrac  # noqa: F401  (imports dolfinx_solver first when present)
from dolfrac import io
from dolfrac.study import run_demo

HERE = Path(__file__).resolve().parent
STATE_COLOURS = {"open": "tab:blue", "stick": "tab:green", "slip": "tab:red"}


def _last(out: Path, pattern: str) -> Path | None:
    files = sorted((out / "steps").glob(pattern)) if (out / "steps").exists() else []
    return files[-1] if files else None


def nf_state(out: Path, nf: int = 1) -> dict:
    """The contact state of crack ``nf`` at the last step of the run in ``out``: its
    length (m) open / stuck / slipping, the largest |g_T| (m), and the facet rows."""
    f = _last(out, "contact_*.csv")
    rows = [r for r in io.read_table(f) if r["crack"] == nf] if f else []
    lengths = {s: float(sum(r["length"] for r in rows if r["state"] == s)) for s in STATE_COLOURS}
    return {"length_m": lengths, "max_slip_m": max((abs(r["g_T"]) for r in rows), default=0.0), "rows": rows}


def plot_contact(path: Path, runs: dict[str, tuple[str, dict]]) -> Path:
    """g_T (mm) along each NF (arc length s, m), one panel per case, the facets coloured by
    their contact state."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(runs), figsize=(3.2 * len(runs), 3.2), sharey=True, squeeze=False)
    for ax, (name, (label, st)) in zip(axes[0], runs.items()):
        for state, colour in STATE_COLOURS.items():
            pts = [(r["s"], 1e3 * r["g_T"]) for r in st["rows"] if r["state"] == state]
            if pts:
                ax.plot(*np.array(pts).T, "o", ms=3, color=colour, label=state)
        ax.set_title(label, fontsize=8)
        ax.set_xlabel("s along the NF (m)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[0][0].set_ylabel("tangential jump g_T (mm)")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def main(argv=None) -> dict:
    study, summaries, rows, out = run_demo(HERE / "natural_fractures.toml", argv, __doc__.splitlines()[0])
    cases, contact = {}, {}
    for run, s in zip(study.runs, summaries):
        d = out / run.name
        row = rows.get(run.name, {})
        entry = {"label": run.label, "status": s.get("status"), "stop_reason": s.get("stop_reason"),
                 "steps": s.get("steps"), "max_deflection_m": row.get("crack0_end_max_deflection_m"),
                 "max_balance": s.get("max_volume_balance_error")}
        if len(run.case.get("crack", [])) > 1:
            st = nf_state(d)
            contact[run.name] = (run.label, st)
            entry["nf"] = {"length_m": st["length_m"], "max_slip_m": st["max_slip_m"]}
            j = d / "junctions.csv"
            entry["decisions"] = [{k: r[k] for k in ("step", "x", "y", "beta_deg", "mu", "mu_c", "decision") if k in r}
                                  for r in io.read_table(j)] if j.exists() else []
            entry["final_junctions"] = s.get("junctions", {}).get("final", [])
        cases[run.name] = entry
    if contact:
        plot_contact(out / "nf_contact.png", contact)
    io.write_json(out / "natural_fractures.json", cases)
    for name, e in cases.items():
        nf = e.get("nf")
        print(f"{name}: {e['status']} ({e['stop_reason']}), deflection {e['max_deflection_m']} m"
              + (f", NF open/stick/slip {nf['length_m']} m, max slip {nf['max_slip_m']:.3g} m, "
                 f"decisions {[x.get('decision') for x in e['decisions']]}" if nf else ""))
    failed = [r.name for r, s in zip(study.runs, summaries) if s.get("status") != "completed"]
    print(f"{len(study.runs) - len(failed)} of {len(study.runs)} runs completed; results in {out}")
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        raise SystemExit(1)
    return cases


if __name__ == "__main__":
    main(sys.argv[1:])
