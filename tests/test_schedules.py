"""Noise schedules against the paper's formulas (hand-computed values)."""
import torch

from core.model.schedules import (MONO, RANDOM, TRAP, ScheduleConfig, hist_schedule, mono_schedule, random_schedule,
                                  sample_hybrid_schedule, trap_schedule)


def test_mono_hand_values():
    # tau = 9, l = 4: clean for t <= 5, then 1/4, 2/4, 3/4, 1 at t = 6..9, noise after
    t = torch.arange(12.0)
    k = mono_schedule(t, 9, 4)
    expect = torch.tensor([0, 0, 0, 0, 0, 0, 0.25, 0.5, 0.75, 1.0, 1.0, 1.0])
    assert torch.allclose(k, expect)


def test_hist_and_trap_hand_values():
    # tau = 19, l = 4, l_ctx = 3, l_hist = 5: hist = clamp((12 - t) / 5, 0, 1)
    t = torch.arange(20.0)
    h = hist_schedule(t, 19, 4, 3, 5)
    assert torch.allclose(h[[0, 7, 8, 10, 12, 13, 19]], torch.tensor([1.0, 1.0, 0.8, 0.4, 0.0, 0.0, 0.0]))
    tr = trap_schedule(t, 19, 4, 3, 5)
    assert torch.allclose(tr, torch.maximum(h, mono_schedule(t, 19, 4)))
    # clean context of l_ctx tokens between the noised past and the window
    assert torch.all(tr[12:16] == 0) and tr[16] == 0.25 and tr[19] == 1.0 and tr[11] == 0.2


def test_broadcasting_and_fractional_tau():
    t = torch.arange(10.0)[None]
    tau = torch.tensor([[9.0], [8.5]])
    k = mono_schedule(t, tau, 4.0)
    assert k.shape == (2, 10)
    assert torch.isclose(k[1, 8], torch.tensor(0.875))


def test_random_schedule_range():
    g = torch.Generator().manual_seed(0)
    k = random_schedule((3, 7), g)
    assert k.shape == (3, 7) and (k >= 0).all() and (k <= 1).all()


def test_hybrid_kinds_follow_their_formulas():
    cfg = ScheduleConfig(p_random=0.2, p_mono=0.4, p_trap=0.4, window=(3, 6), l_ctx=(1, 4), l_hist=(2, 8))
    g = torch.Generator().manual_seed(1)
    k, kind = sample_hybrid_schedule(4000, 20, cfg, g)
    assert k.shape == (4000, 20) and kind.shape == (4000,)
    assert (k >= 0).all() and (k <= 1).all()
    frac = torch.bincount(kind, minlength=3).float() / 4000
    assert torch.allclose(frac, torch.tensor([0.2, 0.4, 0.4]), atol=0.03)
    mono = k[kind == MONO]
    # monotone non-decreasing left to right, ends in pure noise (window inside the crop)
    assert (mono[:, 1:] >= mono[:, :-1] - 1e-6).all() and (mono[:, -1] == 1).all()
    # the window {tau-l+1..tau} lies in the crop: tau >= l-1, so token 0 is at most at level 1/l
    assert (mono[:, 0] <= 1 / 3 + 1e-6).all() and (mono[:, 0] == 0).float().mean() > 0.5
    trap = k[kind == TRAP]
    assert (trap[:, -1] == 1).all()
    rnd = k[kind == RANDOM]
    assert 0.45 < rnd.mean() < 0.55


def test_hybrid_only_random_and_determinism():
    cfg = ScheduleConfig(p_random=1.0, p_mono=0.0, p_trap=0.0)
    k1, kind = sample_hybrid_schedule(8, 40, cfg, torch.Generator().manual_seed(3))
    k2, _ = sample_hybrid_schedule(8, 40, cfg, torch.Generator().manual_seed(3))
    assert (kind == RANDOM).all() and torch.equal(k1, k2)


def test_short_buffer_is_all_noisy_window():
    # a buffer shorter than the window (stream start): tau at the last token, all levels > 0
    cfg = ScheduleConfig(p_random=0, p_mono=1, p_trap=0, window=(10, 10))
    k, _ = sample_hybrid_schedule(16, 3, cfg, torch.Generator().manual_seed(0))
    assert (k > 0).all() and (k[:, -1] == 1).all()
