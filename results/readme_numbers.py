"""The README's result blocks of `linbtf experiment sparse` / `multiplex`, every number from results.json.

    python results/readme_numbers.py sparse results/experiment-sparse/results.json WALL LOAD [WORKERS]
    python results/readme_numbers.py multiplex results/experiment-multiplex/results.json WALL LOAD
    python results/readme_numbers.py bases results/experiment-bases/results.json WALL LOAD

prints the Markdown block that README.md's "What the paper found" sections carry (WALL and LOAD are the
run's wall time and load average, as text); paste it over the old block after a rerun.
"""
import json, os, sys
import numpy as np

BASIS = ("pinv", "tikhonov", "map")


def pct(v, d=1):
    return f"{100 * v:.{d}f} %"


def sparse_block(res, wall, load, workers=7, hl=None):
    c = res["config"]
    syn = res["synthetic"]["kinds"]
    fr = res["at_figure_fraction"]["fraction"]
    first = next(iter(syn.values()))
    i6 = first["fractions"].index(fr)
    out = []
    tile = " with its `tile` kind" if "tile" in syn else ""
    out.append(f"`linbtf experiment sparse --out results/experiment-sparse --workers {workers}` at its defaults, on the "
               f"materials of issue 17{tile} (the parts in {workers} processes, which changes no number; per kind "
               f"{c['train_per_kind']} training materials and 1 held out, {c['size']} x {c['size']} texels on "
               f"`{c['sampling']}`, n = {first['n']:,}, log Y class bases of {c['basis_size']} vectors, greedy "
               f"selection scoring {c['candidates']} random candidates a step; then psm, leave one object out, and "
               f"rti-lion; {wall}, load average {load} on this shared 2-core machine; "
               f"`results/experiment-sparse/results.json`). Relative log Y error of the held-out material at "
               f"{fr:.0%} of the images ({first['budgets'][i6]:,} of {first['n']:,}):")
    out.append("")
    out.append("| kind | plain (eq. 1, k by risk) | Tikhonov (GCV) | MAP | apparent BTF | nearest image | basis floor |")
    out.append("| --- | --- | --- | --- | --- | --- | --- |")
    for kind, e in syn.items():
        i = e["fractions"].index(fr)
        vals = [e["curves"][m][i] for m in ("pinv", "tikhonov", "map", "patch", "naive")]
        best = min(v for v in vals[:3] if v is not None)
        cells = [("-" if v is None else (f"**{v:.4f}**" if v == best else f"{v:.4f}")) for v in vals]
        out.append(f"| {kind} | " + " | ".join(cells) + f" | {e['projection_error']:.4f} |")
    out.append("")
    def at(kind, m, f):
        e = syn[kind]
        return e["curves"][m][e["fractions"].index(f)]
    def bestv(kind, f):
        return min(v for v in (at(kind, m, f) for m in BASIS) if v is not None)
    f0 = first["fractions"][0]
    out.append("| | paper (UBO2014 data, apparent BTFs) | linbtf (synthetic, " + c["sampling"] + ") |")
    out.append("| --- | --- | --- |")
    simple = [k for k in ("wood", "fabric", "leather") if k in syn]
    out.append(f"| simple and moderate materials at ~6 % | good (processed wood, leather) | best basis method at {fr:.0%}: "
               + ", ".join(f"{k} {pct(bestv(k, fr))} ({bestv(k, fr) / syn[k]['projection_error']:.2f}x its basis floor)" for k in simple) + " |")
    if "specular" in syn:
        if "tile" in syn and hl is not None:
            def lin(kind):
                r = next(r for r in hl["kinds"][kind]["map"] if abs(r["fraction"] - fr) < 1e-9)
                return r["linear_y"]
            easy = ", ".join(f"{k} {pct(lin(k))}" for k in simple if k in hl["kinds"])
            t = hl["kinds"]["tile"]
            out.append(f"| very specular materials | break down (wall tiles) | in log Y (the table above) `tile` at "
                       f"{fr:.0%} is only {at('tile', 'map', fr) / syn['tile']['projection_error']:.2f}x its floor; in "
                       f"linear Y (what a rendering shows; `results/highlights.py`) MAP's relative error at {fr:.0%} is "
                       f"{pct(lin('tile'), 0)} for the tile and {pct(lin('specular'), 0)} for the metal, "
                       f"against {easy}: the breakdown reproduces, hidden by log Y, where the near-mirror "
                       f"highlights (the brightest 1 % of entries, {pct(t['highlight_share_of_linear_y_energy'], 2)} of "
                       f"the tile's linear energy) weigh {pct(t['highlight_share_of_log_y_deviation'])} of the "
                       f"deviation; the class basis itself cannot place a new tile's highlights (its floor in "
                       f"linear Y is {pct(t['floor']['linear_y'], 0)}) |")
        elif "tile" in syn:
            out.append(f"| very specular materials | break down (wall tiles) | `tile` (glazed, roughness <= 0.05) at "
                       f"{fr:.0%}: MAP {pct(at('tile', 'map', fr))}, {at('tile', 'map', fr) / syn['tile']['projection_error']:.2f}x "
                       f"its basis floor of {pct(syn['tile']['projection_error'])}; `specular` {pct(bestv('specular', fr))} "
                       f"(floor {pct(syn['specular']['projection_error'])}) in log Y |")
        else:
            out.append(f"| very specular materials | break down (wall tiles) | `specular` at {fr:.0%}: {pct(bestv('specular', fr))} "
                       f"(floor {pct(syn['specular']['projection_error'])}); the synthetic kind is not a wall tile |")
    if "relief" in syn:
        out.append(f"| strong relief | breaks down (carpet) | `relief` at {fr:.0%}: {pct(bestv('relief', fr))}, floor "
                   f"{pct(syn['relief']['projection_error'])}: the basis itself cannot code the held-out relief |")
    out.append(f"| plain solve with ABRDF bases | needs too many images without regularisation | plain (k by risk) over the best "
               f"basis method at {f0:.0%}: " + ", ".join(f"{k} {at(k, 'pinv', f0) / bestv(k, f0):.2f}x" for k in syn)
               + f"; at {fr:.0%}: " + ", ".join(f"{k} {at(k, 'pinv', fr) / bestv(k, fr):.2f}x" for k in syn) + " |")
    out.append(f"| apparent BTFs | the published fix | apparent BTF over the best basis method at {f0:.0%}: "
               + ", ".join(f"{k} {at(k, 'patch', f0) / bestv(k, f0):.2f}x" for k in syn)
               + f"; at {fr:.0%}: " + ", ".join(f"{k} {at(k, 'patch', fr) / bestv(k, fr):.2f}x" for k in syn) + " |")
    out.append("")
    # per fraction: best basis method and its ratio to the floor; the worst ratio of each method to the best
    lines = []
    for kind, e in syn.items():
        cur = {m: np.array([np.nan if v is None else v for v in e["curves"][m]]) for m in e["curves"]}
        best = np.nanmin([cur[m] for m in BASIS], axis=0)
        worst = {m: float(np.nanmax(cur[m] / best)) for m in BASIS}
        lines.append(f"{kind}: from {pct(best[0])} at {e['fractions'][0]:.0%} to {pct(best[-1])} at "
                     f"{e['fractions'][-1]:.0%} (floor {pct(e['projection_error'])}); worst ratio to the best "
                     + ", ".join(f"{m} {worst[m]:.2f}x" for m in BASIS)
                     + f"; greedy kappa {min(e['kappa_greedy']):.3g}-{max(e['kappa_greedy']):.3g} against random "
                       f"{min(e['kappa_random']):.3g}-{max(e['kappa_random']):.3g}")
    out.append("Over all fractions (" + ", ".join(f"{f:.0%}" for f in first["fractions"]) + "), the best basis method per kind: "
               + "; ".join(lines) + ".")
    out.append("")
    for name, label in (("psm", "psm"), ("rti_lion", "rti-lion")):
        r = res.get(name)
        if not r:
            continue
        cur = {m: np.array(v, dtype=float) for m, v in r["curves"].items() if all(x is not None for x in v)}
        best = np.min([cur[m] for m in BASIS], axis=0)
        ratios = {m: cur[m] / best for m in BASIS}
        over = {m: [b for b, x in zip(r["budgets"], ratios[m]) if x > 1.2] for m in BASIS}
        beat = {m: (cur["naive"] / cur[m]) for m in BASIS}
        out.append(f"{label} (budgets {r['budgets'][0]} to {r['budgets'][-1]} lights: "
                   + ", ".join(map(str, r["budgets"])) + "): the worst ratio to the best basis method is "
                   + ", ".join(f"{m} {ratios[m].max():.3f}x" for m in BASIS)
                   + "; budgets above 1.2x: " + (", ".join(f"{m} at {over[m]}" for m in BASIS if over[m]) or "none")
                   + "; the nearest image over each method: "
                   + ", ".join(f"{m} {beat[m].min():.2f}x-{beat[m].max():.2f}x" for m in BASIS) + ".")
    out.append("")
    out.append("| data | lights | plain (eq. 1, k by risk) | Tikhonov (GCV) | MAP | apparent BTF | nearest image | PTM | HSH 2 | HSH 3 |")
    out.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for name in ("psm", "rti_lion"):
        r = res.get(name)
        if not r:
            continue
        t = {}
        for b in dict.fromkeys(min(b, max(r["budgets"])) for b in (6, 9, 12)):
            i = r["budgets"].index(b)
            t[b] = {m: v[i] for m, v in r["curves"].items()}
        for b, row in t.items():
            vals = [row.get(m) for m in ("pinv", "tikhonov", "map", "patch", "naive", "ptm", "hsh2", "hsh3")]
            best = min(v for v in vals if v is not None)
            cells = ["-" if v is None else (f"**{v:.3f}**" if v == best else f"{v:.3f}") for v in vals]
            out.append(f"| {name.replace('_', '-')} | {b} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def multiplex_block(res, wall, load):
    out = []
    g = res["noise_gain"]
    cfg = res["config"]
    at = res["acquisition_time"]
    s = res["summary"]
    si = g["signal_independent"]
    orders = list(si)
    out.append(f"`linbtf experiment multiplex --out results/experiment-multiplex` at its defaults, on the materials of issue 17 ({wall}, load "
               f"average {load} on this shared 2-core machine; `results/experiment-multiplex/results.json`): the "
               f"S-matrix gain against theory, then {len(at['materials'])} synthetic materials "
               f"({', '.join(cfg['kinds'])}; {cfg['size']} x {cfg['size']} texels on Dome II with {cfg['turns']} of "
               f"its 12 turns, {at['lights']} LEDs per view in blocks {' + '.join(map(str, at['blocks']))}, "
               f"linear Y), each denoised with a {at['k']}-vector basis of the other {len(at['materials']) - 1}. "
               "The reference is the single-light acquisition at full auto exposure stored in the same basis; a "
               f"method's time is the shortest at which its error is within {at['tolerance']:.0%} of that.")
    out.append("")
    out.append("| | paper / theory | linbtf |")
    out.append("| --- | --- | --- |")
    out.append(f"| gain, signal-independent noise, n = {', '.join(orders)} | (n+1)/(2 sqrt n) = "
               + ", ".join(f"{si[n]['predicted']:.3f}" for n in orders) + " | measured "
               + ", ".join(f"{si[n]['measured']:.3f}" for n in orders) + " |")
    ph = g["photon"]
    dev = max(abs(m / p - 1) for e in ph.values() for m, p in zip(e["measured"], e["predicted"]))
    big = orders[-1]
    out.append(f"| gain with photon noise | below 1 where photon noise dominates (Ratner and Schechner) | measured "
               f"within {pct(dev)} of the closed form for chi from {min(ph[big]['chi']):g} to {max(ph[big]['chi']):g}; "
               f"break-even at chi = (n-1)/(n+1); {ph[big]['measured'][-1]:.2f} at chi = {ph[big]['chi'][-1]:g} (n = {big}) |")
    den = [m for m in ("multiplexed+auto", "multiplexed+shrink", "multiplexed+project") if m in s]
    out.append("| time saved, multiplexed + denoising | 75 % to 95 % for most materials | median "
               + " / ".join(f"{pct(s[m]['median_saving'])} ({m.split('+')[1]})" for m in den)
               + "; " + "; ".join(f"{m.split('+')[1]} {pct(s[m]['saving_range'][0], 0)} to {pct(s[m]['saving_range'][1])}"
                                  for m in den) + " where it works |")
    fails = "; ".join(f"{m.split('+')[1]}: {', '.join(s[m]['fails']) or 'none'}" for m in den)
    fbt = s.get("fails_by_tolerance", {})
    tol = "; ".join(f"at {float(t):.0%}: " + ", ".join(f"{m.split('+')[1]} {len(v)}" for m, v in d.items())
                    for t, d in fbt.items())
    out.append(f"| failures | some leathers and fabrics with strong demultiplexing noise | at {at['tolerance']:.0%}: {fails} "
               f"(materials never within the tolerance; {tol}) |")
    rp = res.get("real_photographs", {})
    if "objects" in rp:
        tf = {nm: e["time_fraction"] for nm, e in rp["objects"].items()}
        rp_note = ("; per object (single+project / " + " / ".join(den) + "): "
                   + "; ".join(f"{nm} {v['single+project']:.3f} / " + " / ".join("never" if v[m] is None else f"{v[m]:.3f}" for m in den)
                               for nm, v in tf.items()))
        parts = []
        for m in den:
            vals = [v[m] for v in tf.values() if v[m] is not None]
            nf = sum(v[m] is None for v in tf.values())
            parts.append(f"{m.split('+')[1]}: " + (f"{pct(1 - max(vals), 0)} to {pct(1 - min(vals), 0)} less time" if vals else "-")
                         + (f", {nf} never" if nf else ""))
        out.append(f"| real photographs (psm, {rp['lights']} lights, order {rp['lights']}, k = {rp['k']}) | - | " + "; ".join(parts) + " |")
    out.append("")
    sp_, mx_ = s["single+project"], s["multiplexed"]
    mats = at["materials"]
    best = den[0]
    wins = [nm for nm, e in mats.items() if e["time_fraction"][best] is not None
            and (e["time_fraction"]["single+project"] is None or e["time_fraction"][best] < e["time_fraction"]["single+project"])]
    out.append(f"Denoising alone already saves much of the time: single lights stored in the basis reach the "
               f"reference error in a median {pct(sp_['median_time_fraction'])} of the time. Demultiplexing "
               f"without denoising gets there for {len(mats) - len(mx_['fails'])} of {len(mats)} materials only "
               f"(never for {', '.join(mx_['fails']) or 'none'}). Multiplexed + {best.split('+')[1]} is faster than "
               f"denoised single lights for {len(wins)} of {len(mats)} ({', '.join(wins)}); not for "
               f"{', '.join(nm for nm in mats if nm not in wins) or 'none'}. Per material (time fraction single+project / "
               + " / ".join(den) + "; basis misfit): "
               + "; ".join(f"{nm} {e['time_fraction']['single+project'] if e['time_fraction']['single+project'] is None else round(e['time_fraction']['single+project'], 3)} / "
                           + " / ".join("never" if e["time_fraction"][m] is None else f"{e['time_fraction'][m]:.3f}" for m in den)
                           + f" ({e['basis_projection_error']:.3f})" for nm, e in at["materials"].items()) + ".")
    if "objects" in rp:
        out.append("")
        out.append("Time fractions on the psm photographs" + rp_note + ".")
    dt = res.get("denoising_table")
    if dt:
        out.append("")
        cols = list(next(iter(dt["objects"].values())))
        out.append("| object | " + " | ".join(f"**{c}**" if "auto" in c else c for c in cols) + " |")
        out.append("| --- | " + " | ".join("---" for _ in cols) + " |")
        for nm, row in dt["objects"].items():
            out.append(f"| {nm} | " + " | ".join(f"**{row[c]:.4f}**" if "auto" in c else f"{row[c]:.4f}" for c in cols) + " |")
        auto = [row[c] / row["demultiplexed"] for row in dt["objects"].values() for c in cols if "auto" in c]
        proj = [row[c] / row["demultiplexed"] for row in dt["objects"].values() for c in cols if "project" in c or "shrink" in c]
        out.append("")
        out.append(f"Projection and shrinkage are {min(proj):.1f}x to {max(proj):.1f}x the demultiplexed error; `auto` "
                   f"is {min(auto):.3f}x to {max(auto):.3f}x of it on every object and size.")
    return "\n".join(out)


def bases_block(res, wall, load):
    """The table of `linbtf experiment bases` (the paper's section 3.2 / Figure 3) beside the paper's."""
    kinds = res["kinds"]
    n = res["n"]
    k_max = max(res["sizes"]) if res["sizes"] else None

    def match(e):
        return f"{e['size_matching_reference']:,}" if e["size_matching_reference"] else f"> {k_max:,}"

    cls = ", ".join(f"{kd} {match(e['class'])}" for kd, e in kinds.items())
    glb = ", ".join(f"{kd} {match(e['global'])}" for kd, e in kinds.items())
    red = [e[w]["dimensionality_reduction"] for e in kinds.values() for w in ("class", "global")
           if e[w]["dimensionality_reduction"] is not None]
    better = []
    for kd, e in kinds.items():
        c, g = e["class"]["error_at_size"], e["global"]["error_at_size"]
        sizes = [s for s in c if s in g]
        cross = [s for s in sizes if g[s] < c[s]]
        at = {s: f"{s}: {g[s]:.4f} global against {c[s]:.4f} class" for s in sizes}
        if not cross:
            better.append(f"{kd}: class better at every size up to {int(sizes[-1]):,} ({at[sizes[-1]]})")
        elif len(cross) == len(sizes):
            better.append(f"{kd}: global better at every size ({at[sizes[0]]})")
        else:
            better.append(f"{kd}: class better up to {int(sizes[sizes.index(cross[0]) - 1]):,}, global from "
                          f"{int(cross[0]):,} ({at[cross[0]]}; {at[sizes[-1]]})")
    rank = res["reference_rank"]
    refs = ", ".join(f"{kd} {e['reference_error']:.4f}" for kd, e in kinds.items())
    mats = len(res["materials"])
    out = [f"`linbtf experiment bases --out results/experiment-bases --resume` at its defaults ({mats} synthetic "
           f"materials of issue 17, {len(kinds)} kinds, on `{res['sampling']}`, n = {n:,}, rank-{res['rank']} "
           f"per-material log Y fits, {res['rounds']} rounds with one held-out material per kind; {wall} wall, "
           f"load {load}; `results/experiment-bases/`). The reference is each test material's own rank-{rank} "
           f"SVD (mean error {refs}):",
           "",
           "| | paper (Dome II, real materials) | linbtf (synthetic) |",
           "| --- | --- | --- |",
           f"| basis size matching the test material's own rank-{rank} SVD | {res['paper']['basis_size_matching_rank128']} "
           f"| class: {cls}; global: {glb} |",
           f"| dimensionality reduction at that size | {res['paper']['dimensionality_reduction']} | "
           + (f"{100 * min(red):.1f} % to {100 * max(red):.1f} % |" if red else "- |"),
           f"| global against class bases | {res['paper']['global_vs_class']} | {'; '.join(better)} |"]
    return "\n".join(out)


if __name__ == "__main__":
    which, path, wall, load = sys.argv[1:5]
    res = json.load(open(path))
    if which == "sparse":
        # the highlights' scores (results/highlights.py) beside results.json, where they were made
        hl_path = os.path.join(os.path.dirname(path), "highlights.json")
        hl = json.load(open(hl_path)) if os.path.exists(hl_path) else None
        print(sparse_block(res, wall, load, *(int(w) for w in sys.argv[5:6]), hl=hl))
    elif which == "bases":
        print(bases_block(res, wall, load))
    else:
        print(multiplex_block(res, wall, load))
