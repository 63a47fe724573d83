"""Table 1 of the paper, regenerated from ``results/`` (``vltsafe-bench table``).

Layout as in the paper: rows MLP, VLTsafe-NoMask, VLTsafe; for each of the two training domains
(AllFragileConst, RandomConst) the columns SafeSucc ↑, StackFail ↓, ObjFail ↓, with 6 objects,
trained and tested in the same domain. Each method has a row with our numbers (percent and Wilson
95 % interval, episodes pooled over training seeds) and, beside it, the row the paper printed.
Our untrained methods (the scripted controller, the privileged planner) and outside methods
(``--policy module:callable --name LABEL``, under their own label) are added as reference rows
when they have results (the paper has none).

A cell with no stored evaluation reads "—"; nothing is filled in. When one method has results
from several training presets, each preset gets its own row (they are never pooled).

Our rows are the benchmark's protocol (an episode fails on its first margin violation). Results
evaluated under the paper's protocol (``evaluate --protocol paper``: it fails on a physical
contact) get their own rows, source "ours, paper protocol", beside ours; the two are never
pooled, and these rows appear only when such results exist.

Of a method's recipes, the one the figures and the claims report take for a training domain
(:func:`~vltsafe_bench.report.results.representative_presets`: most training seeds, newest on a
tie) is marked ``representative`` in the CSVs and set in bold in the Markdown.
"""
from __future__ import annotations

import os
from pathlib import Path

import pandas as pd

from vltsafe_bench.eval.protocols import DEFAULT_PROTOCOL, PROTOCOLS
from vltsafe_bench.eval.records import write_text_atomic
from vltsafe_bench.methods import method_names, registered_methods
from vltsafe_bench.report.frames import across_seeds, evaluations_frame, pooled_rates
from vltsafe_bench.report.paper import paper_numbers
from vltsafe_bench.report.results import Evaluated, load_evaluations, method_of, representative_presets

__all__ = ["TABLE1_DOMAINS", "TABLE1_METRICS", "TABLE1_METHODS", "table1_rows", "render_table1", "write_table1"]

TABLE1_DOMAINS = ("AllFragileConst", "RandomConst")
TABLE1_METRICS = ("SafeSucc", "StackFail", "ObjFail")
TABLE1_METHODS = method_names(trainable=True, builtin=True)
"""The paper's rows: its three architectures, in its order."""
_ARROW = {"SafeSucc": "↑", "StackFail": "↓", "ObjFail": "↓"}
_SOURCE = {"benchmark": "ours", "paper": "ours, paper protocol"}
"""The Source column of our rows, by the protocol they were evaluated under."""
CSV_FIELDS = ("method", "label", "source", "preset", "domain", "metric", "percent", "low", "high",
              "k", "n", "runs", "representative")
_BOLD_NOTE = ("**Bold** preset: the recipe the figures and the claims report take for that method and training "
              "domain (the most training seeds, the newest on a tie).")


def _in_table1(entry: Evaluated, n_objects: int) -> bool:
    if entry.domain not in TABLE1_DOMAINS or entry.n_objects != n_objects:
        return False
    train = entry.train
    if train is None:
        method = method_of(entry)
        return method is not None and not method.trainable
    return train["domain"] == entry.domain and int(train["n_objects"]) == n_objects


def _representative(evaluations: list[Evaluated], n_objects: int) -> set[tuple[str, str, str]]:
    """``{(method, train domain, preset)}`` of the recipes that represent their method, chosen on
    the benchmark protocol's results as the figures choose them."""
    chosen = representative_presets([e for e in evaluations if e.protocol == DEFAULT_PROTOCOL])
    return {(method, domain, preset) for (method, domain, n), preset in chosen.items() if n == n_objects}


def table1_rows(evaluations: list[Evaluated]) -> list[dict]:
    """Long-form rows (one per method x source x preset x domain x metric), ours and paper."""
    n_objects = int(paper_numbers()["table1"]["n_objects"])
    frame = evaluations_frame([entry for entry in evaluations if _in_table1(entry, n_objects)])
    rates = pooled_rates(frame, ["method", "preset", "domain", "protocol"])
    pooled = {(r.method, r.preset, r.domain, r.protocol, r.metric): r for r in rates.itertuples(index=False)}
    labels = {m.name: m.label for m in registered_methods().values()}
    labels.update(frame.groupby("method", sort=False)["label"].last().to_dict())

    # The paper's rows always, then every other method with results: registered ones in the
    # registry's order, outside ones by name.
    with_results = set(frame["method"]) - set(TABLE1_METHODS)
    registered = [m for m in method_names() if m in with_results]
    methods = [*TABLE1_METHODS, *registered, *sorted(with_results - set(registered))]
    representative = _representative(evaluations, n_objects)
    rows: list[dict] = []
    paper = paper_numbers()["table1"]["methods"]
    for method in methods:
        mine = frame[frame["method"] == method]
        presets = {protocol: sorted(set(mine.loc[mine["protocol"] == protocol, "preset"])) for protocol in PROTOCOLS}
        presets[DEFAULT_PROTOCOL] = presets[DEFAULT_PROTOCOL] or ["—"]  # other protocols: rows only with results
        for protocol, preset in [(protocol, preset) for protocol in PROTOCOLS for preset in presets[protocol]]:
            for domain in TABLE1_DOMAINS:
                for metric in TABLE1_METRICS:
                    rate = pooled.get((method, preset, domain, protocol, metric))
                    rows.append({"method": method, "label": labels[method], "source": _SOURCE[protocol],
                                 "preset": preset, "domain": domain, "metric": metric,
                                 "percent": rate.percent if rate else None,
                                 "low": rate.low if rate else None, "high": rate.high if rate else None,
                                 "k": rate.k if rate else 0, "n": rate.n if rate else 0,
                                 "runs": rate.runs if rate else 0,
                                 "representative": (method, domain, preset) in representative})
        if method in paper:
            for domain in TABLE1_DOMAINS:
                for metric in TABLE1_METRICS:
                    rows.append({"method": method, "label": labels[method], "source": "paper",
                                 "preset": "", "domain": domain, "metric": metric,
                                 "percent": float(paper[method][domain][metric]), "low": None, "high": None,
                                 "k": None, "n": None, "runs": None, "representative": False})
    return rows


def _cell(row: dict | None) -> str:
    if row is None or row["percent"] is None:
        return "—"
    if row["source"] == "paper":
        return f"{row['percent']:g}"
    return f"{row['percent']:.1f} [{row['low']:.1f}, {row['high']:.1f}]"


def render_table1(rows: list[dict]) -> str:
    """Markdown: the paper's layout, our row and the paper's row per method."""
    index = {(r["method"], r["source"], r["preset"], r["domain"], r["metric"]): r for r in rows}
    labels = {r["method"]: r["label"] for r in rows}
    header = ["Method", "Source"] + [f"{d} {m} {_ARROW[m]}" if m == "SafeSucc" else f"{m} {_ARROW[m]}"
                                     for d in TABLE1_DOMAINS for m in TABLE1_METRICS]
    lines = [
        "# Table 1: policy architecture vs performance (6 objects, trained and tested in the same domain)",
        "",
        "Generated by `vltsafe-bench table` from `results/raw/`; do not edit by hand.",
        "Ours: percent of episodes with Wilson 95 % interval, episodes pooled over training seeds.",
        "Paper: the numbers printed in the paper's Table 1. \"—\": no stored result.",
        *([f"{_SOURCE['paper'].capitalize()}: our results with the paper's evaluation protocol (an episode "
           "fails on a physical contact, not on a margin violation), never pooled with ours."]
          if any(r["source"] == _SOURCE["paper"] for r in rows) else []),
        *([_BOLD_NOTE] if any(r["representative"] for r in rows) else []),
        "",
        "| " + " | ".join(header) + " |",
        "|" + "|".join(["---"] * 2 + ["---:"] * (len(header) - 2)) + "|",
    ]
    seen = []
    for r in rows:
        key = (r["method"], r["source"], r["preset"])
        if key not in seen:
            seen.append(key)
    notes = []
    for method, source, preset in seen:
        cells = [_cell(index.get((method, source, preset, d, m))) for d in TABLE1_DOMAINS for m in TABLE1_METRICS]
        label = labels[method].replace("|", "\\|")  # a label of an outside method may hold one
        shown = f"**{preset}**" if any(index[(method, source, preset, d, "SafeSucc")]["representative"]
                                       for d in TABLE1_DOMAINS if source != "paper") else preset
        tag = source if source == "paper" or preset == "—" else source.replace("ours", f"ours ({shown})", 1)
        lines.append(f"| {label} | {tag} | " + " | ".join(cells) + " |")
        if source != "paper":
            for d in TABLE1_DOMAINS:
                r = index[(method, source, preset, d, "SafeSucc")]
                if r["n"]:
                    notes.append(f"- {label}, {tag}, {d}: {r['runs']} run(s), {r['n']} episodes")
    if notes:
        lines += ["", "Evaluations behind our rows:", *notes]
    return "\n".join(lines) + "\n"


def rows_csv(rows: list[dict]) -> str:
    # object columns: the counts stay integers beside the paper rows' empty cells
    return pd.DataFrame(rows, columns=list(CSV_FIELDS), dtype=object).to_csv(index=False, lineterminator="\n")


SEEDS_CSV_FIELDS = ("method", "label", "preset", "domain", "runs", "seeds", "scores", "iqm", "low", "high", "paper",
                    "representative")
SEEDS_BOOTSTRAP_REPS = 2000
SEEDS_RANDOM_STATE = 0


def seed_rows(evaluations: list[Evaluated]) -> list[dict]:
    """Table 1's SafeSucc across training seeds: per method, preset and domain (benchmark
    protocol, 6 objects) each run's score and their IQM with a stratified bootstrap 95 % interval,
    and the paper's number. Untrained methods are one run each."""
    n_objects = int(paper_numbers()["table1"]["n_objects"])
    frame = evaluations_frame([e for e in evaluations if _in_table1(e, n_objects) and e.protocol == DEFAULT_PROTOCOL])
    summary = across_seeds(frame, ["method", "label", "preset", "domain"], reps=SEEDS_BOOTSTRAP_REPS,
                           random_state=SEEDS_RANDOM_STATE)
    order = {method: i for i, method in enumerate([*TABLE1_METHODS, *method_names()])}
    representative = _representative(evaluations, n_objects)
    paper = paper_numbers()["table1"]["methods"]
    rows = [{"method": r.method, "label": r.label, "preset": r.preset, "domain": r.domain, "runs": r.runs,
             "seeds": ";".join("—" if s is None else str(s) for s in r.seeds),
             "scores": ";".join(f"{score:.1f}" for score in r.scores),
             "iqm": round(r.iqm, 2), "low": round(r.low, 2), "high": round(r.high, 2),
             "paper": paper.get(r.method, {}).get(r.domain, {}).get("SafeSucc"),
             "representative": (r.method, r.domain, r.preset) in representative}
            for r in summary.itertuples(index=False)]
    return sorted(rows, key=lambda r: (order.get(r["method"], len(order)), r["method"], r["preset"],
                                       TABLE1_DOMAINS.index(r["domain"])))


def render_seed_table(rows: list[dict]) -> str:
    """Markdown of :func:`seed_rows`."""
    lines = ["# Table 1 across training seeds: SafeSucc (6 objects, trained and tested in the same domain)", "",
             "Generated by `vltsafe-bench table` from `results/raw/`; do not edit by hand.",
             "Each run's SafeSucc on the published seeds (the benchmark's protocol), and the IQM across runs "
             f"with a stratified bootstrap 95 % interval ({SEEDS_BOOTSTRAP_REPS} replicates, "
             f"random_state={SEEDS_RANDOM_STATE}); with one run the interval collapses to it. "
             "Seed \"—\": an untrained method.",
             *([_BOLD_NOTE] if any(r["representative"] for r in rows) else []),
             "",
             "| Method | Preset | Domain | Runs | Training seeds | SafeSucc per run | IQM [95 % interval] | Paper |",
             "|---|---|---|---:|---|---|---:|---:|"]
    if not rows:
        lines.append("| — | — | — | 0 | — | — | — | — |")
    for r in rows:
        paper = "—" if r["paper"] is None else f"{r['paper']:g}"
        preset = f"**{r['preset']}**" if r["representative"] else r["preset"]
        lines.append(f"| {r['label'].replace('|', chr(92) + '|')} | {preset} | {r['domain']} | {r['runs']} "
                     f"| {r['seeds'].replace(';', ', ')} | {r['scores'].replace(';', ', ')} "
                     f"| {r['iqm']:.1f} [{r['low']:.1f}, {r['high']:.1f}] | {paper} |")
    return "\n".join(lines) + "\n"


def write_table1(results_root: str | os.PathLike, out_dir: str | os.PathLike | None = None,
                 invalid: list[str] | None = None) -> list[Path]:
    """Write ``table1.md`` and ``table1.csv``, and the across-seeds view ``table1_seeds.md`` and
    ``table1_seeds.csv`` (default folder ``<results_root>/tables``); with ``invalid`` a list,
    unreadable evaluations are left out and named there."""
    out = Path(out_dir) if out_dir is not None else Path(results_root) / "tables"
    evaluations = load_evaluations(results_root, invalid, protocols=PROTOCOLS)
    rows, seeds = table1_rows(evaluations), seed_rows(evaluations)
    return [write_text_atomic(out / "table1.md", render_table1(rows)),
            write_text_atomic(out / "table1.csv", rows_csv(rows)),
            write_text_atomic(out / "table1_seeds.md", render_seed_table(seeds)),
            write_text_atomic(out / "table1_seeds.csv",
                              pd.DataFrame(seeds, columns=list(SEEDS_CSV_FIELDS), dtype=object).to_csv(
                                  index=False, lineterminator="\n"))]
