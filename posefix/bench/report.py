"""Turn benchmark records into the tables the project reports."""

from __future__ import annotations

from rich.table import Table

from posefix.bench.records import Record, pivot_table


def repair_tables(records: list[Record]) -> list[Table]:
    tables = [pivot_table([r for r in records if r.metric == "r-ADE"], "r-ADE (mm) on the joints missing in the input",
                          rows="method", columns="corruption")]
    last = [r for r in records if r.metric == "r-ADE last frame"]
    if last:
        tables.append(pivot_table(last, "r-ADE (mm) in the last frame only (no later observation; what a forecaster reads most)",
                                  rows="method", columns="corruption"))
    observed = [r for r in records if r.metric == "observed error"]
    if observed:
        tables.append(pivot_table(observed, "error (mm) on observed, noisy joints: input vs after repair",
                                  rows="method", columns="corruption"))
    for metric, title in (("MPJPE", "MPJPE (mm) over every joint against the truth, noisy patterns (the input row: its "
                                    "observed joints)"),
                          ("acceleration error", "acceleration error (mm/frame^2) against the truth, noisy patterns")):
        chosen = [r for r in records if r.metric == metric]
        if chosen:
            tables.append(pivot_table(chosen, title, rows="method", columns="corruption"))
    flags = [r for r in records if r.metric in ("precision", "recall")]
    if flags:
        rows = [Record(f"{r.method}: {r.corruption}", r.corruption, r.metric, r.value, r.n_windows, r.seconds) for r in flags]
        tables.append(pivot_table(rows, "outlier flags (posefix.outliers) against the jumps the corruption made",
                                  rows="method", columns="metric", fmt="{:.2f}"))
    within = [r for r in records if r.metric in ("within uncertainty", "uncertainty rank correlation")]
    if within:
        rows = [Record(f"{r.method}: {'fraction within' if r.metric == 'within uncertainty' else 'rank correlation'}",
                       r.corruption, r.metric, r.value, r.n_windows, r.seconds) for r in within]
        tables.append(pivot_table(rows, "the reported uncertainty on the missing joints: fraction of errors within it "
                                  "(a calibrated 90% radius: 0.85-0.95) and its rank correlation with the error",
                                  rows="method", columns="corruption", fmt="{:.2f}"))
    seconds = [Record(r.method, r.corruption, "seconds", r.seconds, r.n_windows, r.seconds) for r in records
               if r.metric == "r-ADE" and r.kind == "deployable"]
    tables.append(pivot_table(seconds, "seconds for all windows", rows="method", columns="corruption", fmt="{:.2f}"))
    return tables


def forecast_tables(records: list[Record], timing_conditions=("clean", "leg-arm")) -> list[Table]:
    tables = []
    scores = [r for r in records if r.kind != "timing"]
    for condition in dict.fromkeys(r.corruption for r in scores):
        chosen = [r for r in scores if r.corruption == condition]
        unit = "code units of 0.806 mm" if chosen[0].protocol == "cmu-literature" else "mm"
        tables.append(pivot_table(chosen, f"MPJPE ({unit}), input: {condition}", rows="method", columns="metric"))
    timing = [Record(f"{r.corruption}: {r.method}", r.corruption, r.metric, r.value, r.n_windows, r.seconds)
              for r in records if r.kind == "timing" and r.corruption in timing_conditions]
    if timing:
        tables.append(pivot_table(timing, "ms per window by stage (all windows in one batch)", rows="method", columns="metric"))
    return tables


def speed_tables(records: list[Record]) -> list[Table]:
    table = pivot_table(records, "repair speed (50-frame window, 2 threads)", rows="method", columns="metric")
    if any(r.method.startswith("reference") for r in records):
        table.caption = ("x faster: the reference's ms per window at batch 1 with as many samples, over the method's "
                         "(measured in this run)")
    return [table]


def long_table(records: list[Record]) -> Table:
    rows = [Record(f"{r.method}: {r.corruption}", r.corruption, r.metric, r.value, r.n_windows, r.seconds) for r in records]
    table = pivot_table(rows, "one repair of a long sequence (20% of joints missing, 2 threads)", rows="method",
                        columns="metric", fmt="{:.2f}")
    table.caption = ("peak MB above start: the process's memory high-water mark during the repair, above what it held "
                     "before; working MB: that less the output (positions, uncertainty and samples returned)")
    return table


def gap_table(records: list[Record]) -> Table:
    return pivot_table(records, "r-ADE (mm) on the hidden joints: one gap in each 12 s piece (all joints or the right leg, "
                       "N frames)", rows="method", columns="corruption")
