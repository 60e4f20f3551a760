"""Which tempo should the VQ-PAE's tracker channel carry? Per song, the median of the causal beat
tracker's tempo (read at the audio head, after the first 2 s) against librosa's offline tempo of
the song's middle 30 s: within 4 %, an octave off, or other, with and without the tracker's
``refine`` (the period refined within 6 % of the metrical level it chose), and, as a ceiling for
any causal estimate, librosa's own estimator run on the audio heard so far (``feature.tempo`` on
the onset envelope up to t, once a second from 4 s on: the reference's own method, causally). Run on recorded
*training* songs (the first N of split train, and split val), never on the held-out test songs:

    PYTHONPATH=. python docs/experiments/encoder_tracker_tempo.py OUT.json [CORPUS] [N_TRAIN]

(defaults data/corpus and 40). docs/experiments/recorded_music.md says what was chosen.
"""
import json
import sys
from pathlib import Path

import numpy as np

from core.audio.beat_tracker import BeatTracker
from core.audio.io import HOP
from core.eval.recorded import _tempo_class, middle_excerpts
from core.timebase import FPS


def median_tempo(audio: np.ndarray, refine: bool) -> float:
    tr = BeatTracker(lag=0, refine=refine)
    x = np.asarray(audio, np.float64)
    bpm = [tr.step(x[t * HOP:(t + 1) * HOP]).bpm for t in range(len(x) // HOP)]
    return float(np.median(bpm[2 * FPS:]))


def librosa_on_the_past(audio: np.ndarray) -> float:
    import librosa

    from core.audio.io import SR

    env = librosa.onset.onset_strength(y=np.asarray(audio, np.float32), sr=SR)
    fps = SR / 512  # librosa's default hop
    ests = [float(librosa.feature.tempo(onset_envelope=env[:int(t * fps)], sr=SR)[0])
            for t in np.arange(4.0, len(audio) / SR, 1.0)]
    return float(np.median(ests))


def main() -> None:
    out = Path(sys.argv[1])
    corpus = sys.argv[2] if len(sys.argv) > 2 else "data/corpus"
    n_train = int(sys.argv[3]) if len(sys.argv) > 3 else 40
    songs = middle_excerpts(corpus, "train", 30.0, n_train) + middle_excerpts(corpus, "val", 30.0)
    res = {"command": "PYTHONPATH=. python docs/experiments/encoder_tracker_tempo.py " + " ".join(sys.argv[1:]),
           "songs": len(songs), "rows": {}}
    for name in ("as beat lock runs it", "refine", "librosa's estimator on the past"):
        rows = []
        for e in songs:
            r = librosa_on_the_past(e.audio) if name.startswith("librosa") else median_tempo(e.audio, name == "refine")
            rows.append({"id": e.id, "bpm": round(e.bpm, 2), "tracker_bpm": round(r, 2), **_tempo_class(r, e.bpm)})
        res["rows"][name] = {"within_4pct": sum(r["within_4pct"] for r in rows),
                             "octave": sum(r["octave"] for r in rows), "per_song": rows}
        print(name, res["rows"][name]["within_4pct"], "of", len(rows), "within 4 %,",
              res["rows"][name]["octave"], "an octave off", flush=True)
    out.write_text(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
