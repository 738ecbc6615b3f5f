"""docs/results.md and its figures from one benchmark run (paper Figs. 5-8).

Everything numeric in results.md is written from the run's rows, including whether each of the
issue's goals was met; the hand-written discussion lives in `results_notes.md` next to it and is
included as is.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .measurement_doc import section_blocks, write_section

GOALS = [  # (scenario, method, minimum 2 cm success rate)
    ("one_object", "ocmpc", 0.95),
    ("two_objects", "ocmpc", 0.80),
    ("obstacle", "ocmpc", 0.70),
]
STRIP_COLUMNS = 6
COLOURS = {
    "ocmpc": "C0",
    "analytic": "C1",
    "analytic_oracle": "C7",
    "no_interaction": "C2",
    "no_correction": "C3",
    "imp_plan": "C4",
    "imp_inv": "C5",
    "ocmpc_small": "C8",
    "no_interaction_small": "C9",
}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def goal_lines(rows: list[dict]) -> list[str]:
    """One line per goal: measured value and met / MISSED; a goal whose rows were not run says
    so.
    """
    by = {(r["scenario"], r["method"]): r for r in rows}
    out = []
    for scenario, method, minimum in GOALS:
        r = by.get((scenario, method))
        if r is None:
            out.append(f"- {scenario}, {method} >= {100 * minimum:.0f} %: not run")
            continue
        rate = r["success_rate_2cm"]
        out.append(
            f"- {scenario}, {method} >= {100 * minimum:.0f} %: measured {100 * rate:.0f} % "
            f"({r['episodes']} episodes) -> {'met' if rate >= minimum else 'MISSED'}"
        )
    ours, no_in, analytic = (
        by.get(("obstacle", "ocmpc")),
        by.get(("obstacle", "no_interaction")),
        by.get(("obstacle", "analytic")),
    )
    if ours and no_in:
        gap = 100 * (ours["success_rate_2cm"] - no_in["success_rate_2cm"])
        out.append(
            f"- obstacle, ocmpc >= 15 points above w/o IN: {gap:+.0f} points "
            f"({100 * ours['success_rate_2cm']:.0f} vs {100 * no_in['success_rate_2cm']:.0f} %) "
            "-> "
            f"{'met' if gap >= 15 else 'MISSED'}"
        )
    if ours and analytic:
        o, a = ours["success_rate_2cm"], analytic["success_rate_2cm"]
        od, ad = ours["mean_final_distance_m"], analytic["mean_final_distance_m"]
        out.append(
            f"- obstacle, ocmpc above analytic (no oracle): {100 * o:.0f} vs {100 * a:.0f} % at 2 "
            "cm, "
            f"final distance {od:.3f} vs {ad:.3f} m -> {'met' if o > a else 'MISSED'}"
        )
    return out


def plot_curves(rows: list[dict], path: Path) -> None:
    plt = _plt()
    scenarios = list(dict.fromkeys(r["scenario"] for r in rows))
    fig, axes = plt.subplots(1, len(scenarios), figsize=(4.6 * len(scenarios), 3.6), squeeze=False)
    for ax, s in zip(axes[0], scenarios):
        for r in (r for r in rows if r["scenario"] == s):
            ax.plot(r["distance_curve_m"], label=r["method"], color=COLOURS.get(r["method"]))
        ax.axhline(0.02, color="k", lw=0.6, ls=":")
        ax.set(title=s, xlabel="push", ylabel="mean distance to goal (m)", ylim=(0, None))
        ax.grid(alpha=0.3)
    axes[0][-1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_cem(extra: dict, path: Path) -> None:
    """Fig. 8: every iteration's sampled push sequences (blue) and the elites (green) on the
    image.
    """
    plt = _plt()
    cem = extra["cem"]
    fig, axes = plt.subplots(1, len(cem), figsize=(3.6 * len(cem), 3.8), squeeze=False)
    for it, (ax, h) in enumerate(zip(axes[0], cem)):
        ax.imshow(extra["cem_frame"])
        samples = np.asarray(h["samples_px"])  # (S, H, 2, 2): each push start -> end
        elite = np.zeros(len(samples), bool)
        elite[np.asarray(h["elites"], int)] = True

        def strokes(
            seqs: np.ndarray,
        ) -> tuple[np.ndarray, np.ndarray]:  # one segment per push, NaN between
            pts = np.concatenate(
                [seqs.reshape(-1, 2, 2), np.full((seqs.shape[0] * seqs.shape[1], 1, 2), np.nan)], 1
            )
            return pts[..., 0].ravel(), pts[..., 1].ravel()

        ax.plot(*strokes(samples[~elite]), color="tab:blue", lw=0.4, alpha=0.3)
        ax.plot(*strokes(samples[elite]), color="lime", lw=1.2)
        ax.plot(
            *samples[elite][:, 0, 0].T, "o", color="lime", ms=3
        )  # where the first pushes start
        ax.set(title=f"CEM iteration {it + 1}", xticks=[], yticks=[])
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_strip(extras: dict[str, dict], path: Path, columns: int = STRIP_COLUMNS) -> None:
    """Fig. 6: frames of one episode per method, evenly spaced from the start to its last push,
    goal last.
    """
    plt = _plt()
    methods = list(extras)
    fig, axes = plt.subplots(
        len(methods), columns + 1, figsize=(1.6 * (columns + 1), 1.7 * len(methods)), squeeze=False
    )
    for row, m in zip(axes, methods):
        frames, pushes = extras[m]["frames"], extras[m]["pushes_px"]
        for ax, k in zip(row, np.linspace(0, len(frames) - 1, columns).round().astype(int)):
            ax.imshow(frames[k])
            if 0 < k <= len(pushes):
                (u0, v0), (u1, v1) = pushes[k - 1]
                ax.annotate(
                    "", (u1, v1), (u0, v0), arrowprops=dict(arrowstyle="->", color="w", lw=1)
                )
            ax.set(xticks=[], yticks=[], title=f"push {k}")
        row[-1].imshow(extras[m]["goal"])
        row[-1].set(xticks=[], yticks=[], title="goal")
        row[0].set_ylabel(m, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % (Wilson score) interval of a success rate from `successes` of `n` episodes."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def format_table(rows: list[dict]) -> str:
    """The results table; the last two columns: the 2 cm rate's 95 % interval, and per object
    the median over episodes of how far it ever was from its start (what a blocker suffered),
    where the episodes recorded it."""
    head = (
        "| scenario | method | episodes | success 2 cm | success 5 cm | initial m | final m "
        "| pushes | plan ms | 2 cm 95 % | moved m (median, per object) |"
    )
    lines = [head, "|" + "---|" * 11]
    for r in rows:
        lo, hi = wilson_interval(round(r["success_rate_2cm"] * r["episodes"]), r["episodes"])
        moved = " / ".join(f"{v:.3f}" for v in r.get("max_displacement_median_m", [])) or "-"
        lines.append(
            f"| {r['scenario']} | {r['method']} | {r['episodes']} | "
            f"{100 * r['success_rate_2cm']:.0f} % | "
            f"{100 * r['success_rate_5cm']:.0f} % | {r['mean_initial_distance_m']:.3f} | "
            f"{r['mean_final_distance_m']:.3f} | {r['pushes_mean']:.1f} | "
            f"{r['plan_ms_median']:.1f} | {100 * lo:.0f}-{100 * hi:.0f} % | {moved} |"
        )
    return "\n".join(lines)


def _command(cfg: dict) -> str:
    c = cfg["command"]
    return f"ros2 run ocmpc_evaluation {c}" if c.startswith("benchmark") else c


def write_report(
    result: dict,
    extras: dict[tuple[str, str], dict] | None,
    folder: Path,
    supplements: list[tuple[str, dict]] = (),
) -> Path:
    """Figures + results.md in `folder` (with the tables of `supplements` runs); returns
    results.md's path.

    `extras` None: rewrite the text (and the curves, which need only the rows) and keep the CEM and
    strip figures already in `folder` from the run that made them.
    """

    folder.mkdir(parents=True, exist_ok=True)
    rows, cfg = result["rows"], result["config"]
    first = cfg["seed"]
    plot_curves(rows, folder / "results_distance.png")
    figures = [
        "![distance to goal per push](results_distance.png)\n\nMean distance to goal over objects "
        "and "
        "episodes after each push (paper Figs. 5 and 7); an episode that stopped early holds its "
        "last value."
    ]
    if extras is not None:
        cem_key = next(
            (
                k
                for k in (("obstacle", "ocmpc"), ("two_objects", "ocmpc"), ("one_object", "ocmpc"))
                if "cem" in extras.get(k, {})
            ),
            None,
        )
        if cem_key:
            plot_cem(extras[cem_key], folder / "results_cem_samples.png")
        for s in dict.fromkeys(k[0] for k in extras):
            strip = {m: e for (sc, m), e in extras.items() if sc == s and "frames" in e}
            if strip:
                plot_strip(strip, folder / f"results_strip_{s}.png")
    if (folder / "results_cem_samples.png").is_file():
        figures.append(
            "![CEM samples](results_cem_samples.png)\n\nPaper Fig. 8: the S = 200 sampled push "
            "sequences "
            "(blue, one segment per push) and the K = 10 elites (green, dots at the first push's "
            "start) "
            "of each CEM iteration of ocmpc's first plan in the first obstacle episode (seed "
            f"{first})."
        )
    for s in ("one_object", "two_objects", "obstacle"):
        if (folder / f"results_strip_{s}.png").is_file():
            figures.append(
                f"![executed sequences, {s}](results_strip_{s}.png)\n\nPaper Fig. 6: episode seed "
                f"{first} "
                f"of `{s}` for each method, frames evenly spaced to its last push, the goal image "
                "last."
            )
    notes = folder / "results_notes.md"
    text = [
        "# Closed-loop benchmark results",
        "",
        "Generated by `make bench` (`ocmpc_sim_bridge/results_report.py`); do not edit by hand — "
        "the",
        "discussion below the figures comes from `docs/results_notes.md`.",
        "",
        f"Command: `{_command(cfg)}`",
        "",
        f"Protocol: goals {cfg['distance_m']:.3f} m from the start for every object, pushes up to "
        f"{cfg['push_length_m']:.3f} m, {cfg['steps']} pushes at most, an episode stops when the "
        "controller's own "
        f"estimate has every object within {cfg['stop_m']:.3f} m; shapes "
        f"{', '.join(cfg['shapes'])}; "
        f"{cfg['episodes']} episodes per cell (scenario seeds "
        f"{cfg['seed']}..{cfg['seed'] + cfg['episodes'] - 1}, "
        "the same for every method); success = every object within 2 / 5 cm of its goal at the "
        "end (ground "
        f"truth). Wall time {cfg['wall_time_s'] / 60:.1f} min with {cfg['workers']} worker(s) on "
        f"{cfg['cpu_count']} CPU cores.",
        "",
        format_table(rows),
        "",
        "## Goals (2 cm success within the push budget)",
        "",
        *goal_lines(rows),
        "",
        "## Figures",
        "",
        "Every figure is redrawn by the command above.",
        "",
        *[f + "\n" for f in figures],
    ]
    for title, sup in supplements:
        c = sup["config"]
        text += [
            f"## {title}",
            "",
            f"Command: `{_command(c)}` (goals {c['distance_m']:.3f} m, pushes up to "
            f"{c['push_length_m']:.3f} m, horizon cost {c.get('horizon_cost', 'final')}, lambda "
            f"{c['feature_weight']:g}, "
            f"goal yaw {'random' if c.get('turn_goals') else 'kept'}, "
            f"association {'on' if c.get('associate') else 'off'}, {c['episodes']} episodes, "
            f"seeds from {c['seed']}; wall time {c['wall_time_s'] / 60:.1f} min)",
            "",
            format_table(sup["rows"]),
            "",
        ]
        scenarios = list(dict.fromkeys(r["scenario"] for r in sup["rows"]))
        if not set(scenarios) <= {r["scenario"] for r in rows}:  # scenarios of its own: a figure
            name = f"results_distance_{'-'.join(scenarios)}.png"
            plot_curves(sup["rows"], folder / name)
            text += [f"![distance to goal per push, {', '.join(scenarios)}]({name})", ""]
    if result.get("skipped"):
        text += ["## Skipped scenarios", "", *[f"- {e}" for e in result["skipped"]], ""]
    out = folder / "results.md"
    hand = notes.read_text() if notes.is_file() else ""
    kept = [b for b in (section_blocks(out.read_text()) if out.is_file() else []) if b not in hand]
    if kept:  # sections other targets write here (make bench-models, bench-indirect)
        text += ["## Runs written by their own targets (kept when `make bench` rewrites this "
                 "page)", "", *[b + "\n" for b in kept]]
    if hand:
        text += [hand.rstrip(), ""]
    out.write_text("\n".join(text))
    (folder / "results.json").write_text(
        json.dumps({k: v for k, v in result.items() if k != "episodes"}, indent=1)
    )
    print(f"wrote {out} and {len(figures)} figure(s)")
    return out


def load_supplements(items: list[str]) -> list[tuple[str, dict]]:
    """TITLE=JSON arguments -> (title, run result); SystemExit naming a bad one."""
    out = []
    for item in items:
        title, sep, path = item.rpartition("=")  # titles may hold "=", paths do not
        if not sep or not Path(path).is_file():
            raise SystemExit(f"--supplement wants TITLE=JSON of an existing file, got {item!r}")
        out.append((title, json.loads(Path(path).read_text())))
    return out


def main(argv: list[str] | None = None) -> None:
    """`ros2 run ocmpc_evaluation results_report`: rewrite results.md from a run's --json (no
    episodes run).
    """
    import argparse

    ap = argparse.ArgumentParser(description=main.__doc__)
    ap.add_argument("--json", required=True, help="the main run's --json")
    ap.add_argument("--folder", default="docs")
    ap.add_argument("--supplement", action="append", default=[], metavar="TITLE=JSON")
    ap.add_argument(
        "--section",
        default=None,
        metavar="NAME=TITLE",
        help="instead: write the run's table as section NAME of --doc",
    )
    ap.add_argument("--doc", default=None, help="with --section: the markdown page")
    a = ap.parse_args(argv)
    result = json.loads(Path(a.json).read_text())
    if a.section:
        if not a.doc or "=" not in a.section:
            raise SystemExit("results_report: --section NAME=TITLE needs --doc PAGE")
        name, title = a.section.split("=", 1)
        write_section(a.doc, name, table_section(title, result))
        print(f"wrote section '{name}' of {a.doc}")
        return
    write_report(result, None, Path(a.folder), load_supplements(a.supplement))


def table_section(title: str, result: dict) -> str:
    """One run's table with the command that made it and its settings."""
    c = result["config"]
    return (
        f"### {title}\n\nCommand: `{_command(c)}` (camera {c.get('camera', 'model')}, noise "
        f"{c.get('noise', 'none')}, {c['episodes']} episodes from seed {c['seed']}, "
        f"{c['cpu_count']} CPU cores, wall time {c['wall_time_s'] / 60:.1f} min, pushes by the "
        f"{c.get('robot', 'finger')})\n\n"
        + format_table(result["rows"])
        + "\n"
        + "".join(_arm_line(r) for r in result["rows"] if c.get("robot") == "sawyer")
    )


def _arm_line(row: dict) -> str:
    return (f"\n- {row['scenario']}: arm link contacts {row.get('arm_link_contacts', 'n/a')} "
            f"(simulation steps, all episodes), {row.get('robot_s_per_push', float('nan')):.2f} s "
            f"of arm motion per push, {row['refused_pushes_mean']:.2f} pushes refused per episode "
            "(a start on an object or out of reach)\n")


__all__ = ["goal_lines", "load_supplements", "main", "write_report"]


if __name__ == "__main__":
    main()
