"""The distance to human dance of each VAE's reconstructions of the held-out real takes
(docs/experiments/human_dance_vae.md). Run from the repository root with PYTHONPATH set."""
import json, sys, torch, numpy as np
from pathlib import Path
torch.set_num_threads(1)
from core.model.bundle import load_bundle
from core.motion.io import load_motion
from core.motion.rep272 import decode_272
from core.eval.human import human_distance
sets = {}
for name in ("shipped", "synthonly", "mixed"):
    ck = "assets/checkpoints/default" if name == "shipped" else f"data/vae_{name}"
    b = load_bundle(ck)
    out = Path(f"data/vae_rec/{name}_real_test"); out.mkdir(parents=True, exist_ok=True)
    idx = json.loads(Path("data/g1moves/index.json").read_text())
    for c in [c for c in idx["clips"] if c["split"] == "test"]:
        m = load_motion(Path("data/g1moves") / c["motion"])
        x = torch.from_numpy(b.normalizer.normalize(m.features.astype(np.float64))).float()[None]
        with torch.no_grad():
            mu, _ = b.vae.encode(x)
            st = b.vae.init_decode_state(1); rec = []
            for t in range(mu.shape[1]):
                y, st = b.vae.decode_step(mu[:, t], st); rec.append(y[0])
        rec = b.normalizer.denormalize(torch.stack(rec).numpy().astype(np.float64))
        np.save(out / f"{c['id']}.npy", decode_272(rec)["joints"].astype(np.float32))
    sets[f"{name} VAE: reconstructed held-out real takes"] = (str(out), None)
    print(name, flush=True)
res = human_distance("data/g1moves", sets, n_splits=50)
json.dump(res, open("docs/experiments/human_dance_vae_distance.json", "w"), indent=1, default=float)
for k, r in res["rows"].items():
    print(k, {m: round(r[m], 2) for m in ("fid_k", "fid_g", "fid_k_in_place", "div_k")}, {m: round(v["median"], 2) for m, v in res["resampled"][k].items()})
