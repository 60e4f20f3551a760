"""``discoforcing eval report --quick`` end to end on a hand-written corpus and a small random
checkpoint saved to disk; the comparison paragraph is generated from the numbers; bad input is
a clear error."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from test_eval_protocol import make_bundle, make_corpus

PNGS = ("latency_vs_steps.png", "reaction_curves.png", "transition_poses.png", "long_horizon.png")


def save_bundle(bundle, d: Path, encoders=("librosa",)) -> Path:
    """Write a Bundle as a checkpoint directory ``load_bundle`` reads (no music.* needed for librosa)."""
    from core.model.checkpoint import save_module, save_tensors

    d.mkdir(parents=True, exist_ok=True)
    save_module(d / "vae", bundle.vae, "vae")
    bundle.normalizer.save(d / "feature_norm.safetensors")
    save_tensors(d / "latent_norm.safetensors", {"mean": bundle.latent_mean, "std": bundle.latent_std})
    for enc in encoders:
        save_module(d / f"df_{enc}", bundle.denoisers[enc], "denoiser")
    if bundle.ar is not None:
        save_module(d / "ar", bundle.ar, "ar")
    return d


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    root = tmp_path_factory.mktemp("report")
    corpus = make_corpus(root / "corpus")
    ckpt = save_bundle(make_bundle(with_ar=True), root / "ckpt")
    return root, corpus, ckpt


def test_quick_report_writes_readme_results_and_figures(setup, capsys):
    from discoforcing.cli import main

    root, corpus, ckpt = setup
    out = root / "docs_report"
    rc = main(["eval", "report", "--checkpoint", str(ckpt), "--data", str(corpus), "--out", str(out), "--quick",
               "--work", str(root / "work"), "--json"])
    assert rc == 0, capsys.readouterr().err
    summary = json.loads(capsys.readouterr().out)
    assert summary["readme"].endswith("README.md")
    readme = (out / "README.md").read_text()
    for heading in ("## Music-to-dance on the test split", "## Ablations", "## Responsiveness", "## Long horizon",
                    "## Timing targets", "## How this relates to the paper"):
        assert heading in readme
    for png in PNGS:
        data = (out / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000, png
        assert f"({png})" in readme
    res = json.loads((out / "results.json").read_text())
    assert "--quick" in res["command"] and str(ckpt) in res["command"] and res["quick"] is True
    rows = {(r["group"], r["setting"]): r for r in res["ablations"]["rows"]}
    assert ("Reference", "Ground truth (test split)") in rows and ("Baseline", "AR (GRU, no diffusion)") in rows
    assert ("Guidance", "CFG") in rows and ("Denoising steps", "20") in rows
    assert ("Music encoder", "Librosa") not in rows  # only one encoder in this checkpoint
    assert rows[("Denoising steps", "5")]["latency_frames"] == 5 + 3 and rows[("Denoising steps", "20")]["latency_frames"] == 20 + 3
    assert rows[("Baseline", "AR (GRU, no diffusion)")]["latency_frames"] == 1
    ours = rows[("Ours", "DiscoForcing")]
    paper = rows[("Beat lock", "off (the paper's stream)")]  # the baseline row, measured in the same run
    assert paper["latency_frames"] == ours["latency_frames"] - 3 and "the paper's stream" in readme
    assert ours["tick_ms_p50"] > 0 and ours["bas"] is not None and ours["n_clips"] == 2
    assert set(res["responsiveness"]) >= {"stop_s", "restart_s", "realign_beats", "speed_curves", "trials"}
    assert len(res["long_horizon"]["blocks"]) == 4
    # the timing targets: the shipped stream beside the paper's, measured in this run
    tg = res["targets"]
    assert set(tg["rows"]) == {"shipped", "paper_stream"} and tg["seeds"] == [0]
    for r in tg["rows"].values():
        assert r["sessions"]["0"]["n_trials"] == 1 and set(r["met"]) == set(tg["targets"])
    assert tg["rows"]["shipped"]["bas"] == pytest.approx(ours["bas"]) and tg["rows"]["paper_stream"]["bas"] == pytest.approx(paper["bas"])
    assert "the paper's stream (baseline)" in readme.split("## Timing targets")[1]
    assert "NOT comparable" in res["comparison"] and res["comparison"] in readme
    # the stream's controls and model in the paper's names, from what was run
    c = res["controls"]
    assert (f"guidance scale ω = {c['guidance']:.2f}" in readme and f"window l = {c['window']} tokens" in readme
            and f"l_ctx = {c['l_ctx']} and l_hist = {c['l_hist']}" in readme)
    T = res["model"]["T"]
    assert T == 24 and f"attends to T = {T} tokens" in readme
    text = json.dumps(res)
    assert "NaN" not in text and "Infinity" not in text


def test_refresh_reruns_one_section_and_keeps_the_others(setup, tmp_path, capsys):
    """--refresh responsiveness re-measures that section (here with more trials) and keeps the
    ablation rows and the long session of the report already there, bit for bit; the README
    names the refresh. A missing report, another checkpoint, or changed checkpoint files are
    clear errors that leave the report as it was."""
    import shutil

    from discoforcing.cli import main

    root, corpus, ckpt = setup
    out = tmp_path / "rep"
    base = ["eval", "report", "--checkpoint", str(ckpt), "--data", str(corpus), "--out", str(out), "--quick"]
    assert main(["eval", "report", "--checkpoint", str(ckpt), "--data", str(corpus), "--out", str(tmp_path / "none"),
                 "--quick", "--refresh", "responsiveness"]) == 2
    assert "no report to refresh" in capsys.readouterr().err
    assert main(base) == 0
    capsys.readouterr()
    before = json.loads((out / "results.json").read_text())
    assert before["checkpoint_digest"] and before["responsiveness"]["n_trials"] == 1
    assert main(base + ["--refresh", "responsiveness", "--trials", "2", "--json"]) == 0, capsys.readouterr().err
    after = json.loads((out / "results.json").read_text())
    assert after["responsiveness"]["n_trials"] == 2 and len(after["responsiveness"]["trials"]) == 2
    assert after["settings"]["n_trials"] == 2
    for kept in ("ablations", "long_horizon", "command", "created", "corpus", "machine", "runtime_s"):
        assert after[kept] == before[kept], kept
    (ref,) = after["refreshed"]
    assert ref["sections"] == ["responsiveness"] and "--refresh responsiveness" in ref["command"]
    readme = (out / "README.md").read_text()
    assert "Responsiveness re-measured" in readme and ref["command"] in readme and before["command"] in readme
    assert "over 2 scripted trials" in after["comparison"] or "2 scripted trials" in readme
    # the timing targets alone make their clips and sessions afresh; the full run took the ablation
    # rows' clips and the responsiveness section's sessions: the same figures either way
    assert main(base + ["--refresh", "targets", "--json"]) == 0, capsys.readouterr().err
    assert json.loads((out / "results.json").read_text())["targets"] == before["targets"]

    other = shutil.copytree(ckpt, tmp_path / "ckpt2")
    assert main(["eval", "report", "--checkpoint", str(other), "--data", str(corpus), "--out", str(out), "--quick",
                 "--refresh", "responsiveness"]) == 2
    assert "refresh it with the same --checkpoint" in capsys.readouterr().err
    # the same path with other weights: the kept rows would no longer belong to it
    moved = tmp_path / "moved"
    shutil.copytree(out, moved)
    res = json.loads((moved / "results.json").read_text())
    res["checkpoint_digest"] = "0" * 16
    res["refreshed"][-1]["checkpoint_digest"] = "0" * 16  # the newest digest on record is what is checked
    (moved / "results.json").write_text(json.dumps(res))
    assert main(["eval", "report", "--checkpoint", str(ckpt), "--data", str(corpus), "--out", str(moved), "--quick",
                 "--refresh", "responsiveness"]) == 2
    assert "changed since" in capsys.readouterr().err
    assert json.loads((moved / "results.json").read_text()) == res


def test_comparison_paragraph_states_the_measured_numbers():
    from core.eval.report_paper import comparison_paragraph

    def row(group, name, **m):
        return {"group": group, "setting": name, "latency_frames": 10, "tick_ms_p50": 20.0, **m}

    rows = [row("Reference", "Ground truth (test split)", fid_k=3.0, fid_g=2.0, bas=0.25),
            row("Ours", "DiscoForcing", fid_k=20.0, fid_g=9.0, bas=0.23, fsr=0.1),
            row("Guidance", "CFG", fid_k=30.0, fid_g=9.5, bas=0.22, fsr=0.12),
            row("Guidance", "TG", fid_k=20.0, fid_g=9.0, bas=0.23, fsr=0.1)]
    text = comparison_paragraph(rows, None, None, "synth", 5)
    assert "From CFG to temporal guidance (TG): FID_k 30.00 → 20.00 (lower, better), paper 23.23 → 18.87 (lower)" in text
    assert "BAS 0.2200 → 0.2300 (higher, better), paper 0.238 → 0.244 (higher)" in text
    assert "agrees with the paper's AIST++ ablation for 4 of the 4 metric(s) that changed" in text
    assert "NOT comparable" in text and "5 test clips" in text


def test_report_bad_input_is_a_clear_error(setup, tmp_path, capsys):
    from discoforcing.cli import main

    _, corpus, ckpt = setup
    assert main(["eval", "report", "--data", str(corpus)]) == 2
    assert "--out" in capsys.readouterr().err
    train_only = make_corpus(tmp_path / "train_only", spec=(("train", 100, 2.0),))
    assert main(["eval", "report", "--checkpoint", str(ckpt), "--data", str(train_only), "--out", str(tmp_path / "o"),
                 "--quick"]) == 2
    assert "no clips in split ['test']" in capsys.readouterr().err
    no_audio = make_corpus(tmp_path / "no_audio", spec=(("test", 100, 2.0), ("test", 140, 2.0)), audio=False)
    assert main(["eval", "report", "--checkpoint", str(ckpt), "--data", str(no_audio), "--out", str(tmp_path / "o"),
                 "--quick"]) == 2
    assert "has audio" in capsys.readouterr().err
    assert main(["eval", "report", "--checkpoint", str(ckpt), "--data", str(corpus), "--out", str(tmp_path / "o"),
                 "--quick", "--ablation-checkpoint", "nodir"]) == 2
    assert "NAME=DIR" in capsys.readouterr().err


def test_cli_protocol_generates_and_scores(setup, tmp_path, capsys):
    from discoforcing.cli import main

    _, corpus, ckpt = setup
    out = tmp_path / "pred"
    assert main(["eval", "protocol", "--checkpoint", str(ckpt), "--data", str(corpus), "--out", str(out),
                 "--max-clips", "2", "--seconds-cap", "1.5", "--window", "4", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["n_pred_clips"] == 2 and r["latency_frames"] == 4 + 3 and r["reference_split"] == "train"
    assert {"fid_k", "fid_g", "div_k", "div_g", "bas", "fsr", "pfc", "tick_ms_p50"} <= set(r)
    assert sorted(p.name for p in out.glob("*.npz")) == ["c2.npz", "c3.npz"]


def test_streamed_model_reads_T_and_the_schedule_mix(tmp_path):
    from types import SimpleNamespace

    from core.eval.report import streamed_model
    from core.eval.report_readme import controls_lines

    bundle = SimpleNamespace(denoisers={"vqpae": SimpleNamespace(cfg=SimpleNamespace(max_tokens=28))})
    (tmp_path / "df_vqpae.json").write_text(json.dumps(
        {"kind": "denoiser", "schedule": {"p_random": 0.2, "p_mono": 0.4, "p_trap": 0.4}, "train_schedule": "hybrid"}))
    m = streamed_model(bundle, "vqpae", tmp_path)
    assert m == {"encoder": "vqpae", "T": 28, "train_schedule": "hybrid",
                 "schedule": {"random": 0.2, "monotonic": 0.4, "trapezoid": 0.4}}
    assert streamed_model(bundle, "vqpae", None) == {"encoder": "vqpae", "T": 28}
    lines = controls_lines({"controls": {"guidance": 1.0, "window": 10, "steps": 1, "l_ctx": 8, "l_hist": 8,
                                         "sampler": "tg", "encoder": "vqpae"}, "model": m})
    assert "ω = 1.00" in lines[0] and "10 denoising steps" in lines[0] and "v = v_hist + ω (v_cond − v_hist)" in lines[0]
    assert "T = 28 tokens" in lines[1] and "random 20 %, monotonic 40 %, trapezoid 40 %" in lines[1]
    assert controls_lines({}) == []


def test_report_recorded_section_on_imported_songs(setup, tmp_path, capsys):
    """With --recorded, the report streams the shipped and the paper's stream on the held-out
    recorded songs and writes their table; without recorded songs the section says why."""
    import numpy as np
    import soundfile as sf

    from core.data.music_import import import_music
    from core.data.synth import SR, spec_from_plan, synthesize_track
    from discoforcing.cli import main

    root, corpus, ckpt = setup
    for seed, bpm, style in ((31, 150, "dnb"), (32, 118, "house")):
        (tmp_path / "pkg").mkdir(exist_ok=True)
        bars = int(np.ceil(10 * bpm / 240)) + 1
        sf.write(tmp_path / "pkg" / f"song{seed}.wav",
                 synthesize_track(spec_from_plan(seed, 10.0, [(style, bpm, bars, "drop")])).audio, SR)
    songs = tmp_path / "songs"
    import_music([tmp_path / "pkg"], songs, test_packages=("pkg",), test_split="recorded_test", min_seconds=5.0)
    out = tmp_path / "rep"
    rc = main(["eval", "report", "--checkpoint", str(ckpt), "--data", str(corpus), "--out", str(out), "--quick",
               "--recorded", str(songs), "--json"])
    assert rc == 0, capsys.readouterr().err
    res = json.loads((out / "results.json").read_text())
    rec = res["recorded"]
    assert rec["songs"] == 2 and rec["packages"] == ["pkg"] and "--recorded" in res["command"]
    for stream in ("shipped", "paper_stream"):
        o = rec["streams"][stream]["overall"]
        assert o["songs"] == 2 and o["bas"] is not None and o["bas_chance"] is not None
    assert rec["streams"]["paper_stream"]["controls"]["beat_lock"] == 0
    assert "librosa" in rec["music_probe"] and 0 <= rec["music_probe"]["librosa"]["synth_test"]["phase_err"] <= 0.5
    lib = rec["music_probe"]["librosa"]  # the synthesized test tracks against librosa's beats too
    assert 0 <= lib["synth_test_librosa_beats"]["phase_err"] <= 0.5 and lib["phase_err_ratio_librosa_beats"] > 0
    readme = (out / "README.md").read_text()
    assert "## Recorded music (held-out songs)" in readme and "the paper's stream (baseline)" in readme
    # the report's own corpus has no recorded songs: the section is skipped, with the reason
    out2 = tmp_path / "rep2"
    assert main(["eval", "report", "--checkpoint", str(ckpt), "--data", str(corpus), "--out", str(out2), "--quick"]) == 0
    res2 = json.loads((out2 / "results.json").read_text())
    assert "no recorded clips" in res2["recorded"]["skipped"] or "recorded" in res2["recorded"]["skipped"]
    assert "Not measured:" in (out2 / "README.md").read_text()


def test_timing_targets_are_judged_per_run_and_scaled_to_the_trials():
    """A row meets a count target only if every sampling seed's run does (scaled to its trials);
    the clip targets are thresholds; an unmeasured figure is None, not a pass."""
    from core.eval.targets import targets_met

    row = {"gain_share": 0.61, "hit_depth": 0.25, "stop_on_beat": 0.84,
           "sessions": {"0": {"n_trials": 12, "stop_within_1s": 12, "restart_within_1s": 11, "realign_within_2": 10},
                        "100": {"n_trials": 12, "stop_within_1s": 10, "restart_within_1s": 12, "realign_within_2": 9}}}
    met = targets_met(row)
    assert met == {"gain_share": True, "hit_depth": True, "stop_on_beat": False, "stop_within_1s": True,
                   "restart_within_1s": True, "realign_within_2": False}
    half = {"sessions": {"0": {"n_trials": 6, "stop_within_1s": 5, "restart_within_1s": 6, "realign_within_2": 5}}}
    assert targets_met(half) == {"gain_share": None, "hit_depth": None, "stop_on_beat": None, "stop_within_1s": True,
                                 "restart_within_1s": True, "realign_within_2": True}
