"""`snapbench design sequence | stats | grid`: orderings, signals and statistics (S7)."""

from __future__ import annotations

import json
import sys
import time

import click

from .common import BadInput, EXIT_NO_SOLUTION, JSON, design, midi_voice, read_melody, writable_file


@design.command("sequence", short_help="Threshold orderings that play a sequence, with their signals (S7).")
@click.option("--melody", help="Built-in melody name (ode-to-joy).")
@click.option("--notes", help='Symbols separated by spaces, e.g. "B4 B4 C5 D5".')
@click.option("--midi", type=click.Path(dir_okay=False), help="Monophonic MIDI file.")
@midi_voice
@click.option("--max-solutions", default=100, show_default=True, type=click.IntRange(min=0),
              help="How many solutions to list.")
@click.option("--signals", "n_signals", default=10, show_default=True,
              type=click.IntRange(min=0),
              help="How many of the listed solutions get their pressure signal (each is built "
                   "and checked note by note: 0.1 s for a 5,000-note sequence).")
@click.option("--count-budget", "budget_s", default=3.0, show_default=True,
              type=click.FloatRange(min=0, min_open=True),
              help="Seconds for counting the solutions exactly; past it the count is a lower "
                   "bound, said so (weakly constrained sequences have astronomically many).")
@JSON
def design_sequence(melody, notes, midi, track, channel, max_solutions, n_signals, budget_s, as_json):
    """Every threshold ordering (s_max, s_min) that plays a sequence, with its pressure signal.

    A signal step ["up", X] raises the pressure to just above p_max of X; ["down", X] lowers it
    to just below p_min of X. The preparation starts with every actuator retracted. The count
    is exact (Python integers) unless it would take longer than --count-budget.
    Exit status 1 when no ordering exists (the reason goes to stderr).
    """
    from ..design.sequence import melodies, solver as sequence, signal

    w = read_melody(melody, notes, midi, track, channel)
    t0 = time.perf_counter()
    result = sequence.solve(w, max_solutions=max_solutions, count_budget_s=budget_s)
    seconds = time.perf_counter() - t0
    sols = []
    for i, s in enumerate(result.solutions):
        sig = signal.make_signal(w, s.s_max, s.s_min).as_json() if i < n_signals else None
        sols.append({"s_max": s.s_max, "s_min": s.s_min, "signal": sig})
    alphabet = melodies.sort_alphabet(result.alphabet)
    count = (f"{result.solution_count} solution(s)" if result.count_exact else
             f"at least {result.solution_count} solutions (counting stopped after "
             f"{budget_s:g} s: a lower bound; --count-budget for more)")
    if as_json:
        click.echo(json.dumps({
            "sequence": w,
            "alphabet": alphabet,
            "explored": result.explored,
            "solution_count": result.solution_count,
            "count_exact": result.count_exact,
            "solutions": sols,
        }))
    else:
        click.echo(f"sequence: {len(w)} notes over {len(alphabet)} symbols: {' '.join(alphabet)}")
        click.echo(f"explored {result.explored} partial orderings in {seconds * 1e3:.1f} ms; "
                   f"{count}")
        for i, s in enumerate(sols, 1):
            click.echo(f"\nsolution {i}")
            click.echo(f"  s_max (ascending p_max): {' < '.join(map(str, s['s_max']))}")
            click.echo(f"  s_min (ascending p_min): {' < '.join(map(str, s['s_min']))}")
            sig = s["signal"]
            if sig is None:
                continue
            prep = " ".join(f"{k}:{x}" for k, x in sig["preparation"]) or "(none)"
            click.echo(f"  preparation: {prep}   sounds: {' '.join(sig['preparation_notes']) or '-'}")
            perf = " ".join(f"{k}:{x}" for k, x in sig["performance"])
            click.echo(f"  performance ({len(sig['performance'])} steps): {perf}")
        if len(sols) > n_signals:
            click.echo(f"\n(signals for the first {n_signals}; --signals N for more)")
        if result.solution_count > len(sols):
            more = result.solution_count - len(sols)
            click.echo(f"\n({'at least ' if not result.count_exact else ''}{more} more not "
                       "listed; raise --max-solutions to list them)")
    if not result.feasible:
        click.echo("no solution: " + (sequence.explain_unplayable(w) or ""), err=True)
        sys.exit(EXIT_NO_SOLUTION)


@design.command("stats", short_help="alpha, mu and eta of one (n, h) cell (S7.5, Fig. S24).")
@click.option("--n", "n", required=True, type=click.IntRange(min=1), help="Sequence length.")
@click.option("--h", "h", required=True, type=click.IntRange(min=1),
              help="Number of distinct symbols (actuators).")
@click.option("--exhaustive", is_flag=True, help="Evaluate all S(n,h) sequences.")
@click.option("--samples", type=click.IntRange(min=1),
              help="Monte Carlo: this many distinct uniformly drawn sequences (default 10^4).")
@click.option("--seed", type=int, default=None, help="Seed for Monte Carlo sampling.")
@JSON
def design_stats(n, h, exhaustive, samples, seed, as_json):
    """S7.5 statistics of one (n, h) cell: alpha, mu, eta (Fig. S24).

    Without --exhaustive or --samples the cell is exhaustive when S(n,h) <= 10^4 and 10^4
    Monte Carlo samples otherwise, as in the paper.
    """
    from ..design.sequence import stats

    if exhaustive and samples:
        raise BadInput("give --exhaustive or --samples, not both")
    if h > n:
        raise BadInput(f"--h {h} is larger than --n {n}: a sequence of n notes has at most n symbols")
    kwargs = {"seed": seed}
    if exhaustive:
        kwargs["exhaustive"] = True
    elif samples:
        kwargs["exhaustive"] = False
        kwargs["samples"] = samples
    cell = stats.cell_stats(n, h, **kwargs)
    d = cell.as_json()
    if as_json:
        out = {k: d[k] for k in ("n", "h", "population", "sequences", "feasible", "alpha", "mu",
                                 "eta", "exhaustive", "seconds")}
        click.echo(json.dumps(out))
    else:
        click.echo(f"(n, h) = ({n}, {h}): S(n,h) = {cell.population}; "
                   f"{'exhaustive' if cell.exhaustive else 'Monte Carlo'} over {cell.sequences}")
        click.echo(f"  alpha = {cell.alpha:.6f}  ({cell.feasible} playable)")
        click.echo(f"  mu    = {cell.mu if cell.mu is None else f'{cell.mu:.4g}'}")
        click.echo(f"  eta   = {cell.eta:.4g}")
        click.echo(f"  {cell.seconds:.2f} s")


@design.command("grid", short_help="The Fig. S24 grid of alpha, mu and eta over n (S7.5).")
@click.option("--n-max", default=16, show_default=True, type=click.IntRange(1, 40))
@click.option("--n-min", default=1, show_default=True, type=click.IntRange(1, 40))
@click.option("--workers", default=2, show_default=True, type=click.IntRange(1, 256))
@click.option("--samples", default=10_000, show_default=True, type=click.IntRange(min=1),
              help="Monte Carlo samples where S(n,h) exceeds 10^4.")
@click.option("--seed", default=1, show_default=True, type=int)
@click.option("--budget", "budget_s", default=4.0, show_default=True, type=float,
              help="Seconds per cell for the full evaluation behind mu and eta (alpha always "
                   "uses every sequence); 0 means no limit.")
@click.option("--out", type=click.Path(dir_okay=False), help="Write the cells as JSON.")
@click.option("--plot", type=click.Path(dir_okay=False), help="Fig. S24 heat maps (.png/.svg).")
def design_grid(n_max, n_min, workers, samples, seed, budget_s, out, plot):
    """The Fig. S24 grid of alpha, mu and eta over n <= N_MAX, with a progress bar."""
    from ..design.sequence import stats

    if n_min > n_max:
        raise BadInput(f"--n-min {n_min} is larger than --n-max {n_max}")
    if out:
        writable_file(out, "--out", (".json",))
    if plot:
        writable_file(plot, "--plot", (".png", ".svg"))
    t0 = time.perf_counter()
    cells = stats.grid(n_max, n_min=n_min, workers=workers, samples=samples, seed=seed,
                       budget_s=budget_s or None)
    elapsed = time.perf_counter() - t0
    if out:
        with open(out, "w") as f:
            json.dump({"elapsed_s": elapsed, "budget_s": budget_s, "cells": cells}, f, indent=1)
    if plot:
        from ..design.figures import plot_s24

        plot_s24(cells, plot)
    click.echo(f"{len(cells)} cells in {elapsed:.1f} s on {workers} worker(s)")
    click.echo("n   min alpha (at h)   cells where mu/eta used a subset")
    for n in range(n_min, n_max + 1):
        row = [c for c in cells if c["n"] == n]
        worst = min(row, key=lambda c: c["alpha"])
        partial = [c["h"] for c in row if c["full_sequences"] < c["sequences"]]
        click.echo(f"{n:<3} {worst['alpha']:.4f} (h={worst['h']})   {partial or '-'}")

