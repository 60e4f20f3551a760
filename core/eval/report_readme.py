"""The report's README.md, written from its results dict (``write_readme``)."""
from __future__ import annotations

from pathlib import Path

from core.eval.report_tables import fmt, long_horizon_table, metrics_table, responsiveness_table


# Sections measured by their own commands, each on its own page (they need data this report
# does not read: the imported real dance, the recorded songs, the G1 in physics).
RELATED = [
    "## Beyond the synthesized test split", "",
    "- **Distance to human dance** (FID_k / FID_g / Div against the G1 Moves captures, with their split-half floor): "
    "[`human_dance.md`](human_dance.md), made by `discoforcing eval human`.",
    "- **Recorded music**, how the songs are fetched, annotated and split, and what training on them changed: "
    "[`../experiments/recorded_music.md`](../experiments/recorded_music.md).",
    "- **The G1** on the corpus, the model's dance and real human dance in physics: [`../robot/README.md`](../robot/README.md).",
    "",
]


def controls_lines(res: dict) -> list[str]:
    """The stream's controls and model in the paper's names (ω, l, l_ctx, l_hist, T, the schedules)."""
    c, m = res.get("controls") or {}, res.get("model") or {}
    if not c:
        return []
    guided = ("temporal guidance (TG): v = v_hist + ω (v_cond − v_hist), v_hist from the clean history under the "
              "monotonic schedule without music, v_cond from the trapezoid-noised history with music"
              if c.get("sampler") == "tg" else "classifier-free guidance (CFG)")
    lines = [f"- Stream controls (the paper's names; the studio's knobs): guidance scale ω = {fmt(c.get('guidance'))}, "
             f"window l = {c.get('window')} tokens (a token is refined at each of its l window positions: "
             f"{int(c.get('window') or 0) * int(c.get('steps') or 1)} denoising steps), l_ctx = {c.get('l_ctx')} and l_hist = {c.get('l_hist')} (the trapezoid schedule's clean context "
             f"before the window and its ramp of noised history, in tokens), {guided}; music encoder "
             f"{c.get('encoder')}. The ablation rows change one of these at a time."]
    if m.get("T") is not None:
        s = m.get("schedule")
        mix = (f"; trained on the hybrid schedule: random {100 * s['random']:.0f} %, monotonic {100 * s['monotonic']:.0f} %, "
               f"trapezoid {100 * s['trapezoid']:.0f} % of batches (noise levels k in [0, 1] per token)" if s else "")
        lines.append(f"- The diffusion model attends to T = {m['T']} tokens (l of them in the window, the rest "
                     f"history){mix}.")
    return lines


def _rec_row(name: str, r: dict | None, paper: dict | None = None) -> str:
    """One row of the recorded-music tables; with ``paper``, its figures in brackets after each."""
    keys = (("bas", 3), ("bas_chance", 3), ("gain", 3), ("hit_depth", 2), ("stop_on_beat", 2))
    if not r:
        return f"| {name} | – |" + " – |" * len(keys)
    cells = [fmt(r.get(k), nd) + (f" ({fmt(paper.get(k), nd)})" if paper is not None else "") for k, nd in keys]
    return f"| {name} | {r['songs']} | " + " | ".join(cells) + " |"


def recorded_lines(rec: dict | None) -> list[str]:
    """The recorded-music section: the shipped and the paper's stream and the corpus dancer on
    the held-out recorded songs, per tempo band and package, and the music probe on them."""
    if not rec:
        return []
    lines = ["## Recorded music (held-out songs)", ""]
    if rec.get("skipped"):
        return lines + [f"Not measured: {rec['skipped']}. Import recorded songs with `discoforcing data import-music` "
                        "(`make checkpoint RECORDED=1` does) and pass the corpus with `--recorded`.", ""]
    st, dancer = rec["streams"], rec.get("dancer")
    head = "| | songs | BAS (own beats) | BAS (another song's: chance) | gain | hit depth | stop on beat |"
    rule = "|---|---|---|---|---|---|---|"
    lines += [
        f"{rec['songs']} songs of split `{rec['split']}` of `{rec['corpus']}` (packages {', '.join(rec['packages'])}: "
        f"never trained on), {rec['seconds']:g} s from the middle of each, streamed by the live engine on a virtual "
        f"clock (seed {rec['seed']} + i). Beats: {rec['beats']}. Hit depth: the speed on the beat over the largest "
        "speed between beats (lower = a clearer stop); stop on beat: the share of beat intervals whose speed minimum "
        "lies within 0.1 beat of a beat.", "", head, rule,
        _rec_row("**shipped stream** (beat lock, stand still in silence)", st["shipped"]["overall"]),
        _rec_row("the paper's stream (baseline)", st["paper_stream"]["overall"]),
        _rec_row("the corpus dancer on the offline annotations", dancer and dancer["overall"]), "",
        "Per tempo band and package (shipped stream; the paper's stream in brackets):", "", head, rule]
    for key in ("per_tempo_band", "per_package"):
        lines += [_rec_row(name, r, st["paper_stream"][key].get(name) or {}) for name, r in st["shipped"][key].items()]
    probe = rec.get("music_probe") or {}
    names = {k: v for k, v in (("vqpae", "VQ-PAE"), ("librosa", "librosa baseline")) if k in probe}
    if names:
        def tempo(p: dict) -> str:
            t = p.get("song_tempo")
            return f"{t['within_4pct']:.0%} / {t['octave']:.0%} / {t['other']:.0%}" if t else "–"
        rows = [("beat phase error, synthesized test split (beats; chance 0.25)",
                 lambda p: fmt(p["synth_test"]["phase_err"], 3)),
                ("beat phase error, held-out recorded songs", lambda p: fmt(p["recorded_fit_synth"]["phase_err"], 3)),
                ("ratio recorded / synthesized", lambda p: fmt(p.get("phase_err_ratio"), 2)),
                ("beat phase error, synthesized test split against librosa's offline beats (20 s mid-track)",
                 lambda p: fmt((p.get("synth_test_librosa_beats") or {}).get("phase_err"), 3)),
                ("ratio recorded / synthesized, both against librosa's beats",
                 lambda p: fmt(p.get("phase_err_ratio_librosa_beats"), 2)),
                ("songs with the tempo readout within 4 % / an octave off / other", tempo)]
        lines += ["", "The music probe (`core.audio.probe`: a ridge map from the music features c_t to beat phase and "
                  "tempo, fitted on the train split of the report's corpus) and each encoder's own tempo readout "
                  "(its median after 2 s) against librosa's offline tempo of each excerpt:", "",
                  "| | " + " | ".join(names.values()) + " |", "|---|" + "---|" * len(names)]
        lines += [f"| {label} | " + " | ".join(f(probe[k]) for k in names) + " |" for label, f in rows]
    bt = rec.get("beat_tracker")
    if bt:
        lines += ["", f"The causal beat tracker that times beat lock, read {bt['lag_frames']} frames behind the audio "
                  f"(the shipped latency): phase error {fmt(bt.get('phase_err'), 3)} beats against the offline beats, "
                  f"tempo within 4 % on {bt['within_4pct']:.0%} of the songs ({bt['octave']:.0%} an octave off)."]
    return lines + [""]


def targets_lines(tg: dict | None) -> list[str]:
    """The timing targets: the shipped and the paper's stream on the synthesized test split,
    against the targets of ``core.eval.targets`` (a mark where a row meets one)."""
    if not tg:
        return []
    T, n12, g = tg["targets"], tg["targets_of_trials"], tg["corpus_dancers"]
    seeds = ", ".join(str(s) for s in tg["seeds"])
    gain_t = None if g.get("bas_gain") is None else T["gain_share"] * g["bas_gain"]

    def mark(ok):
        return " ✓" if ok else ""

    def counts(row, key, chance=None):
        runs = list(row["sessions"].values())
        cells = [f"{r[key]}" + (f" ({r[chance]})" if chance else "") for r in runs]
        return ", ".join(cells) + f" of {runs[0]['n_trials']}" + mark(row["met"][key]) if runs else "–"

    head = ("| | beat gain (share of the dancers') | BAS / against another clip's beats | hit depth | stop-on-beat "
            f"| stops within 1 s of a mute | dances again within 1 s | re-aligned within 2 beats (chance) |")
    lines = [
        "## Timing targets (synthesized test split)",
        "",
        f"The shipped stream and the paper's stream (its baseline: beat lock and hold off), measured in this run. Clip "
        f"figures on the {tg['max_clips'] or 'all'} test clips of the tables above; the counts over {tg['n_trials']} "
        f"scripted sessions (the responsiveness script) for each sampling seed ({seeds}). Beat gain: BAS minus the "
        "same motion's BAS against another clip's beats. ✓: the target is met (for the counts, in every seed's run). "
        "Two trainings of the recipe: "
        "[`../experiments/training-seeds.md`](../experiments/training-seeds.md).",
        "",
        head,
        "|---|---|---|---|---|---|---|---|",
        f"| target | ≥ {fmt(gain_t, 3)} ({T['gain_share']:g} of the dancers') | | ≤ {T['hit_depth']:g} | ≥ {T['stop_on_beat']:g} "
        f"| ≥ {T['stop_within_1s']} of {n12} | ≥ {T['restart_within_1s']} of {n12} | ≥ {T['realign_within_2']} of {n12} |",
        f"| the corpus dancers | {fmt(g.get('bas_gain'), 3)} | {fmt(g.get('bas'), 3)} / {fmt(g.get('bas_chance'), 3)} "
        f"| {fmt(g.get('hit_depth'), 2)} | {fmt(g.get('stop_on_beat'), 2)} | | | |",
    ]
    for key, name in (("shipped", "**shipped stream**"), ("paper_stream", "the paper's stream (baseline)")):
        r = tg["rows"].get(key)
        if not r:
            continue
        lines.append(
            f"| {name} | {fmt(r['bas_gain'], 3)} ({fmt(r['gain_share'], 2)}){mark(r['met']['gain_share'])} "
            f"| {fmt(r['bas'], 3)} / {fmt(r['bas_chance'], 3)} | {fmt(r['hit_depth'], 2)}{mark(r['met']['hit_depth'])} "
            f"| {fmt(r['stop_on_beat'], 2)}{mark(r['met']['stop_on_beat'])} | {counts(r, 'stop_within_1s')} "
            f"| {counts(r, 'restart_within_1s')} | {counts(r, 'realign_within_2', 'realign_within_2_antiphase')} |")
    return lines + [""]


def write_readme(res: dict, out: Path) -> Path:
    rows = res["ablations"]["rows"]
    main_rows = [r for r in rows if r["group"] in ("Reference", "Ours", "Baseline", "Checkpoint")]
    abl_rows = [r for r in rows if r["group"] in ("Music encoder", "Guidance", "Denoising steps", "Beat lock")]
    s = res["settings"]
    resp, lh = res.get("responsiveness"), res.get("long_horizon")
    lines = [
        "# DiscoForcing: streaming evaluation report",
        "",
        f"Generated {res['created']} by\n\n```\n{res['command']}\n```\n",
        *[f"{', '.join(r['sections']).replace('_', ' ').capitalize()} re-measured {r['created']} by\n\n```\n{r['command']}\n```\n"
          + f"(torch threads {r['machine']['threads']}, 1-min load average {fmt(r['machine']['load_avg_start'], 1)} at the start, "
          f"{r['runtime_s']['total'] / 60:.1f} min; the other sections are the first run's.)\n"
          for r in res.get("refreshed", [])],
        f"Checkpoint `{res['checkpoint']}`; corpus `{res['corpus']['dir']}` (source: {res['corpus']['source']}, "
        f"{res['corpus']['n_test_used']} of {res['corpus']['n_test']} test clips with audio"
        + (f", each cut to {s['seconds_cap']:g} s" if s.get("seconds_cap") else "") + "); FID reference: the "
        f"{res['ablations']['reference_split']} split ({res['corpus']['n_reference']} clips); feature protocol "
        f"`{res['ablations']['protocol']}`. Machine: {res['machine']['cores']} CPU cores, torch threads "
        f"{res['machine']['threads']}, {res['machine']['device']}, 1-min load average {fmt(res['machine']['load_avg_start'], 1)} at "
        f"the start and {fmt(res['machine']['load_avg_end'], 1)} at the end (tick times are wall clock: a load above the "
        f"core count inflates them). Wall time {res['runtime_s']['total'] / 60:.1f} min.",
    ]
    if res.get("quick"):
        lines += ["", "> **Quick smoke run** (`--quick`): two 1.5-second clips, one 5-second responsiveness trial and a 6-second long session. The numbers "
                      "below only show that the pipeline runs; they measure nothing."]
    lines += [
        "",
        "## How the numbers are made",
        "",
        "- Every clip is generated by the live engine (`core.engine.Engine.tick`, the studio's code path) on a "
        "virtual clock: one tick per 30 Hz music frame, the audio up to the playhead only (no lookahead beyond the "
        "declared latency), from the rest pose, clip *i* with seed `seed + i` in every row.",
        "- Metrics are the field's (`core.eval.evaluate.evaluate_dirs`): FID<sub>k</sub>/FID<sub>g</sub> and diversity "
        "on AIST++ kinetic/geometric features (Bailando), BAS against the clip's annotated music beats (copied from the "
        "GT clip), FSR (Lodge), PFC (EDGE). Div → means closer to the GT row is better (the paper's →).",
        "- tick ms = wall time of one engine tick (music encoding + one sampler step + decode + FK) on this CPU, the "
        "analogue of the paper's ms/frame; latency frames = the engine's algorithmic delay (the window length l).",
        *controls_lines(res),
        "",
        "## Music-to-dance on the test split",
        "",
        "Layout of the paper's Tables 1–2. *GT motion, shuffled music* scores the GT test motion against another "
        "test clip's beats: the BAS that motion unrelated to the music gets (chance level).",
        "",
        metrics_table(main_rows, with_group=False),
        "",
        "## Ablations",
        "",
        "Layout of the paper's ablation table; <u>underlined</u> = the shipped setting. Rows that share a setting "
        "(VQ-PAE = TG = 10 steps) are one run, as in the paper.",
        "",
        metrics_table(abl_rows, with_group=True),
        "",
    ]
    if (out / "latency_vs_steps.png").exists():
        lines += ["![latency vs steps](latency_vs_steps.png)", "",
                  "Left: compute per tick and the algorithmic latency against the window length (the number of "
                  "denoising steps each token receives). Right: FID<sub>k</sub> and BAS at each window.", ""]
    if resp is not None:
        sc = resp["script"]
        lines += [
            "## Responsiveness: mute, resume, tempo switch",
            "",
            f"Scripted sessions on test tracks: track A for {sc['play_s']:g} s, muted for {sc['mute_s']:g} s, A again "
            f"for {sc['resume_s']:g} s, then an abrupt switch to a track B with a different tempo for {sc['switch_s']:g} s. "
            "*Stop*: seconds after the mute until the mean joint speed stays below 10% of the dancing level (median "
            "speed over the second half of the first play) for 0.25 s. *Restart*: seconds after the resume until it "
            "stays above 50% of that level. *Re-align*: B's annotated beats (placed at the switch) that pass before "
            "three consecutive motion beats each lie within ±3 frames of one of them (half time counts); *chance*: the "
            "same count against B's beats shifted by half a beat. Times are music time (what the studio "
            f"shows with its audio delayed by the latency); a live input adds {resp['latency_s'] * 1000:.0f} ms. "
            "*never* = did not happen within the part.",
            "",
            responsiveness_table(resp),
            "",
            "![reaction curves](reaction_curves.png)",
            "",
        ]
        if resp.get("warnings"):
            lines += ["Warnings: " + "; ".join(resp["warnings"]), ""]
        if (out / "transition_poses.png").exists():
            lines += ["Poses of trial 0 around each transition (side view, every 6 frames over ±1.5 s):", "",
                      "![transition poses](transition_poses.png)", ""]
    if lh is not None:
        lines += [
            "## Long horizon",
            "",
            f"One continuous {lh['minutes']:g}-minute session over the test tracks in turn, a switch every "
            f"{lh['switch_s']:g} s ({lh['n_switches']} switch{'es' if lh['n_switches'] != 1 else ''}), seed {lh['seed']}, blocks of {lh['block_minutes']:g} min. "
            "Within body limits: pelvis 0.4–1.4 m, mean joint speed ≤ 6 m/s, no joint > 5 cm under the floor "
            "(`core.eval.streaming.DEFAULT_LIMITS`) and every joint inside its range of motion (joint limits: "
            "`JOINT_ANGLE_LIMITS_DEG`, largest rotation from the T-pose per joint, no knee or elbow bent backwards by "
            "more than 15°; the corpus's 109 k frames are all inside). Travel: the root's largest horizontal distance "
            "from where the session started (reported, not a limit). Floor penetration: frames with a joint > 2 cm under "
            "the floor. Frozen: frames with music whose speed is < 10% of block 1's median. Exploded: a joint > 1.5 m "
            f"from the pelvis. Whole session: tick {fmt(lh['tick_ms_p50'], 1)} ms p50 / {fmt(lh['tick_ms_p99'], 1)} ms p99 "
            f"(real-time factor {fmt(lh['rtf'], 2)}), {lh['n_errors']} engine errors.",
            "",
            long_horizon_table(lh),
            "",
            "![long horizon](long_horizon.png)",
            "",
        ]
    lines += targets_lines(res.get("targets"))
    lines += recorded_lines(res.get("recorded"))
    lines += ["## How this relates to the paper", "", res["comparison"], ""]
    warn = sorted({w for r in rows for w in r.get("warnings", [])})
    if warn:
        lines += ["## Warnings from the metrics", ""] + [f"- {w}" for w in warn[:30]] + [""]
    lines += ["All numbers, per-trial values and curves: [`results.json`](results.json).", ""]
    lines += RELATED
    path = out / "README.md"
    path.write_text("\n".join(lines))
    return path
