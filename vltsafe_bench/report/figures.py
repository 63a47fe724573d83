"""Fig. 3 and Fig. 4 of the paper, regenerated from ``results/`` (``vltsafe-bench plot``).

* **Fig. 3**, clutter generalisation: SafeSucc, StackFail and ObjFail against the number of
  objects (2–14) for policies trained in AllFragileConst with 6 objects and tested in
  AllFragileConst; the training count is marked by a dotted black line.
* **Fig. 4**, constraint compositions: SafeSucc against the number of objects in RandomConst for
  VLTsafe policies trained in FixedConst and in RandomConst (6 objects); a star marks each
  policy's result in its own training domain with 6 objects.

Both figures also draw the untrained methods (the scripted controller and the privileged planner,
in grey and red, and outside methods brought with ``--policy module:callable --name LABEL``,
under their own label) as reference lines. Every series carries the ``label`` it is drawn with.

Each learned method is drawn by one recipe per training domain, the one the claims report uses:
the preset with the most training seeds, on a tie the newest
(:func:`~vltsafe_bench.report.results.representative_presets`), so the figure compares the
methods rather than a project's recipe history; ``all_presets=True`` (``vltsafe-bench plot
--all-presets``) draws every recipe.

Our points are percentages of episodes pooled over training seeds with Wilson 95 % intervals
(error bars), each training run's own value as a small dot beside them when a series has several,
and every label says how many runs and episodes per point stand behind it; the paper's values
(docs/reference.md §9.6) are drawn beside them as dashed lines with hollow markers. Missing
results are left out of the plot, never interpolated; a series with no result at all is listed
in the figure's note. Files are written as PNG and PDF (Agg backend).
"""
from __future__ import annotations

import os
from collections import defaultdict
from pathlib import Path

from vltsafe_bench.cells import N_OBJECTS
from vltsafe_bench.eval.metrics import outcome_rates
from vltsafe_bench.files import write_file_atomic
from vltsafe_bench.methods import registered_methods
from vltsafe_bench.report.paper import paper_numbers
from vltsafe_bench.report.results import (
    Evaluated,
    load_evaluations,
    method_label,
    method_of,
    policy_key,
    representative_presets,
)

__all__ = ["fig3_series", "fig4_series", "fig4_reference_series", "plot_fig3", "plot_fig4", "write_figures"]

FIG3_METRICS = ("SafeSucc", "StackFail", "ObjFail")
_DOMAIN_COLOURS = {"FixedConst": "tab:purple", "RandomConst": "tab:blue"}


_SPARE_COLOURS = ("tab:brown", "tab:pink", "tab:olive", "tab:cyan")
"""For methods without a colour of their own: the tab10 colours no method or domain here uses."""


def _colour(method: str) -> str | None:
    registered = registered_methods().get(method)
    if registered is not None and registered.colour is not None:
        return registered.colour
    # A stable colour per name, so one outside method has the same colour in both figures.
    return _SPARE_COLOURS[sum(method.encode()) % len(_SPARE_COLOURS)]


def _untrained(entry: Evaluated) -> bool:
    method = method_of(entry)
    return method is not None and not method.trainable


def _drawn(evaluations: list[Evaluated], all_presets: bool) -> list[Evaluated]:
    """The evaluations a figure draws: the untrained methods' and, of each learned policy, those
    of its representative recipe (every recipe's with ``all_presets``)."""
    if all_presets:
        return evaluations
    chosen = representative_presets(evaluations)
    kept = []
    for entry in evaluations:
        method, domain, n_train, preset = policy_key(entry)
        if n_train is None or chosen.get((method, domain, n_train)) == preset:
            kept.append(entry)
    return kept


def _pooled_by_n(entries: list[Evaluated]) -> dict[int, dict[str, list]]:
    """``{n: {run id: records}}``: each point's episodes, by the training run they came from."""
    by_n: dict[int, dict[str, list]] = defaultdict(lambda: defaultdict(list))
    for entry in entries:
        by_n[entry.n_objects][entry.run_id].extend(entry.records)
    return by_n


def _series(by_n: dict[int, dict[str, list]], metric: str, label: str) -> dict:
    """A point per n: the episodes of all runs pooled (Wilson interval), and each run's own value."""
    xs, ys, lo, hi, ns, per_run = [], [], [], [], [], []
    for n in sorted(by_n):
        runs = by_n[n]
        rate = outcome_rates([record for run in sorted(runs) for record in runs[run]])[metric]
        xs.append(n)
        ys.append(rate.percent)
        lo.append(rate.percent - rate.low)
        hi.append(rate.high - rate.percent)
        ns.append(rate.n)
        per_run.append([outcome_rates(runs[run])[metric].percent for run in sorted(runs)])
    return {"label": label, "n_objects": xs, "percent": ys, "err_low": lo, "err_high": hi, "episodes": ns,
            "runs": per_run}


def _count_label(series: dict) -> str:
    """``"2 runs, 400 ep/point"``: how much stands behind a series' points."""
    runs = max((len(values) for values in series["runs"]), default=0)
    episodes = sorted(set(series["episodes"]))
    per_point = f"{episodes[0]}" if len(episodes) == 1 else f"{episodes[0]}-{episodes[-1]}"
    return f"{runs} run{'s' if runs != 1 else ''}, {per_point} ep/point"


def fig3_series(evaluations: list[Evaluated], all_presets: bool = False) -> dict[tuple[str, str], dict[str, dict]]:
    """``{(method, preset): {metric: series}}`` for policies trained in AllFragileConst-N6
    (and the untrained methods), tested in AllFragileConst; a series' ``label`` is the method's
    label, with the preset of a trained policy in brackets. One preset per method unless
    ``all_presets`` (module docstring)."""
    spec = paper_numbers()["fig3"]
    groups: dict[tuple[str, str], list[Evaluated]] = defaultdict(list)
    for entry in _drawn(evaluations, all_presets):
        if entry.domain != spec["eval_domain"]:
            continue
        method, train_domain, train_n, preset = policy_key(entry)
        trained_here = train_domain == spec["train"]["domain"] and train_n == spec["train"]["n_objects"]
        if _untrained(entry) or trained_here:
            groups[(method, preset)].append(entry)
    out = {}
    for (method, preset), entries in groups.items():
        label = method_label(entries[0]) + ("" if preset == "—" else f" ({preset})")
        out[(method, preset)] = {m: _series(_pooled_by_n(entries), m, label) for m in FIG3_METRICS}
    return out


def fig4_series(evaluations: list[Evaluated], all_presets: bool = False) -> dict[tuple[str, str], dict]:
    """``{(train domain, preset): {"curve": series, "star": rate or None}}`` for VLTsafe trained
    with 6 objects in FixedConst or RandomConst; one preset per training domain unless
    ``all_presets``."""
    spec = paper_numbers()["fig4"]
    curves: dict[tuple[str, str], list[Evaluated]] = defaultdict(list)
    stars: dict[tuple[str, str], list] = defaultdict(list)
    for entry in _drawn(evaluations, all_presets):
        method, train_domain, train_n, preset = policy_key(entry)
        if method != spec["method"] or train_domain not in spec["policies"] or train_n != spec["train_n_objects"]:
            continue
        if entry.domain == spec["eval_domain"]:
            curves[(train_domain, preset)].append(entry)
        if entry.domain == train_domain and entry.n_objects == train_n:
            stars[(train_domain, preset)].extend(entry.records)
    out = {}
    for key in sorted(set(curves) | set(stars)):
        star = outcome_rates(stars[key])["SafeSucc"] if stars.get(key) else None
        label = f"{key[0]}-trained" + ("" if key[1] == "—" else f" ({key[1]})")
        out[key] = {"curve": _series(_pooled_by_n(curves.get(key, [])), "SafeSucc", label), "star": star}
    return out


def fig4_reference_series(evaluations: list[Evaluated]) -> dict[str, dict]:
    """``{method: SafeSucc series}`` of the untrained methods tested in Fig. 4's domain."""
    spec = paper_numbers()["fig4"]
    groups: dict[str, list[Evaluated]] = defaultdict(list)
    for entry in evaluations:
        if _untrained(entry) and entry.domain == spec["eval_domain"] and not entry.train:
            groups[entry.method].append(entry)
    return {method: _series(_pooled_by_n(entries), "SafeSucc", method_label(entries[0]))
            for method, entries in groups.items()}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out_dir: Path, stem: str) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for ext in ("png", "pdf"):
        # Fixed metadata keeps the PDF byte-stable across regenerations.
        metadata = {"CreationDate": None} if ext == "pdf" else {"Software": None}
        target = write_file_atomic(out_dir / f"{stem}.{ext}",
                                   lambda tmp: fig.savefig(tmp, dpi=150, bbox_inches="tight", metadata=metadata))
        written.append(target)
    return written


def _errorbar(ax, series: dict, **style) -> None:
    if not series["n_objects"]:
        return
    ax.errorbar(series["n_objects"], series["percent"], yerr=[series["err_low"], series["err_high"]],
                capsize=3, marker="o", **style)
    if any(len(values) > 1 for values in series["runs"]):  # single training runs, beside their pool
        xs = [n for n, values in zip(series["n_objects"], series["runs"]) for _ in values]
        ax.plot(xs, [v for values in series["runs"] for v in values], linestyle="none", marker=".",
                markersize=5, alpha=0.5, color=style.get("color"))


def plot_fig3(evaluations: list[Evaluated], out_dir: str | os.PathLike, all_presets: bool = False) -> list[Path]:
    plt = _pyplot()
    spec = paper_numbers()["fig3"]
    ours = fig3_series(evaluations, all_presets)
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharex=True)
    for ax, metric in zip(axes, FIG3_METRICS):
        for (method, preset), by_metric in sorted(ours.items()):
            series = by_metric[metric]
            _errorbar(ax, series, color=_colour(method), label=f"{series['label']}, ours ({_count_label(series)})")
        for method, values in spec["methods"].items():
            ax.plot(spec["n_objects"], values[metric], linestyle="--", marker="o", markerfacecolor="none",
                    color=_colour(method), alpha=0.7, label=f"{registered_methods()[method].label}, paper")
        ax.axvline(spec["train"]["n_objects"], color="black", linestyle=":", linewidth=1.2)
        ax.set_title(f"{metric} (%) {'↑' if metric == 'SafeSucc' else '↓'}")
        ax.set_xlabel("number of objects")
        ax.set_xticks(list(N_OBJECTS))
        ax.set_ylim(-2, 102)
        ax.grid(alpha=0.3)
    missing = [registered_methods()[m].label for m in spec["methods"] if not any(k[0] == m for k in ours)]
    note = f"no results yet: {', '.join(missing)}" if missing else ""
    handles, labels = axes[0].get_legend_handles_labels()
    # Below the axes, never over them: its top edge at the figure's bottom (saved with a tight box).
    fig.legend(handles, labels, loc="upper center", ncol=max(1, min(3, len(labels))), fontsize=8,
               bbox_to_anchor=(0.5, 0.0))
    fig.suptitle("Fig. 3: clutter generalisation (trained in AllFragileConst, 6 objects, dotted line; "
                 "tested in AllFragileConst)" + (f"\n{note}" if note else ""), fontsize=10,
                 y=1.08 if note else 1.02)
    written = _save(fig, Path(out_dir), "fig3")
    plt.close(fig)
    return written


def plot_fig4(evaluations: list[Evaluated], out_dir: str | os.PathLike, all_presets: bool = False) -> list[Path]:
    plt = _pyplot()
    spec = paper_numbers()["fig4"]
    ours = fig4_series(evaluations, all_presets)
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for (train_domain, preset), data in ours.items():
        colour = _DOMAIN_COLOURS.get(train_domain)
        label = data["curve"]["label"]
        _errorbar(ax, data["curve"], color=colour, label=f"{label}, ours ({_count_label(data['curve'])})")
        if data["star"] is not None:
            ax.plot([spec["train_n_objects"]], [data["star"].percent], marker="*", markersize=14, color=colour,
                    linestyle="none", label=f"{label}, ours, in {train_domain}")
    for train_domain, values in spec["policies"].items():
        colour = _DOMAIN_COLOURS.get(train_domain)
        ax.plot(spec["n_objects"], values["SafeSucc"], linestyle="--", marker="o", markerfacecolor="none",
                color=colour, alpha=0.7, label=f"{train_domain}-trained, paper")
        ax.plot([spec["train_n_objects"]], [values["training_domain_point"]], marker="*", markersize=14,
                markerfacecolor="none", color=colour, linestyle="none")
    for method, series in sorted(fig4_reference_series(evaluations).items()):
        _errorbar(ax, series, color=_colour(method), label=f"{series['label']}, ours ({_count_label(series)})")
    missing = [d for d in spec["policies"] if not any(k[0] == d for k in ours)]
    title = "Fig. 4: VLTsafe tested in RandomConst (star: own training domain, 6 objects)"
    if missing:
        title += "\nno results yet: " + ", ".join(f"{d}-trained" for d in missing)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("number of objects")
    ax.set_ylabel("SafeSucc (%) ↑")
    ax.set_xticks(list(N_OBJECTS))
    ax.set_ylim(-2, 102)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.02, 0.5))  # beside the axes, never over a curve
    written = _save(fig, Path(out_dir), "fig4")
    plt.close(fig)
    return written


def write_figures(results_root: str | os.PathLike, out_dir: str | os.PathLike | None = None,
                  which: tuple[str, ...] = ("fig3", "fig4"), invalid: list[str] | None = None,
                  all_presets: bool = False) -> list[Path]:
    """Write the requested figures (default folder ``<results_root>/figures``); with ``invalid``
    a list, unreadable evaluations are left out and named there; ``all_presets`` draws every
    recipe of a learned method, not only its representative one."""
    out = Path(out_dir) if out_dir is not None else Path(results_root) / "figures"
    evaluations = load_evaluations(results_root, invalid)
    written: list[Path] = []
    if "fig3" in which:
        written += plot_fig3(evaluations, out, all_presets)
    if "fig4" in which:
        written += plot_fig4(evaluations, out, all_presets)
    return written
