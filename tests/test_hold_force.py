"""The per-attempt hold-force distribution (pure: no simulator)."""

import math

import numpy as np
import pytest
import torch

from maniskill_tactile.grasp.episode import EpisodeConfig, HoldForce, _squeeze_servo
from maniskill_tactile.grasp.planner import GraspPerturbation


def test_fixed_is_its_value():
    assert HoldForce("fixed", 7.0).draw([0, 1, 2]).tolist() == [7.0, 7.0, 7.0]


@pytest.mark.parametrize("kind", ["uniform", "log_uniform"])
def test_draws_are_per_attempt_and_reproducible(kind):
    d = HoldForce(kind, 5.0, 20.0)
    a = d.draw([3000, 3001, 3002])
    # one attempt's force depends on its own seed only, not on which attempts share the batch
    assert d.draw([3001])[0] == a[1] and d.draw([9, 3002, 7])[1] == a[2]
    assert len(set(a.tolist())) == 3 and ((a >= 5.0) & (a <= 20.0)).all()


def test_uniform_and_log_uniform_have_their_analytic_medians():
    seeds = range(4000)
    u = HoldForce("uniform", 5.0, 20.0).draw(seeds)
    lg = HoldForce("log_uniform", 5.0, 20.0).draw(seeds)
    # uniform: median (5 + 20) / 2 = 12.5; log-uniform: the geometric mean sqrt(5 * 20) = 10
    assert np.median(u) == pytest.approx(12.5, abs=0.4)
    assert np.median(lg) == pytest.approx(math.sqrt(5 * 20), abs=0.4)
    # log-uniform puts as many draws in 5-10 N as in 10-20 N
    assert np.mean(lg < 10.0) == pytest.approx(0.5, abs=0.03)


def test_per_weight_scales_the_draw_by_each_objects_weight():
    seeds = [5, 6, 7]
    ratio = HoldForce("log_uniform", 0.15, 4.0, per_weight=True)
    newtons = HoldForce("log_uniform", 0.15, 4.0)
    masses = np.array([0.03, 1.0, 0.5])
    # the same seed draws the same multiple; a 1 kg object's hold is that multiple of 9.81 N
    np.testing.assert_allclose(ratio.forces(seeds, masses), newtons.draw(seeds) * masses * 9.81)
    assert newtons.forces(seeds, None).tolist() == newtons.draw(seeds).tolist()  # newtons ignore the mass
    with pytest.raises(ValueError, match="one positive mass per attempt"):
        ratio.forces(seeds, [0.1, 0.2])
    with pytest.raises(ValueError, match="one positive mass per attempt"):
        ratio.forces(seeds, [0.1, 0.0, 0.2])


def test_cover_widens_each_objects_range_to_include_the_newton_levels():
    seeds = list(range(3000))
    plain = HoldForce("log_uniform", 0.15, 4.0, per_weight=True)
    cover = HoldForce("log_uniform", 0.15, 4.0, per_weight=True, cover=[1.0, 8.0])
    w = lambda m: m * 9.81  # noqa: E731
    light, heavy, middle = [0.05] * 3000, [1.4] * 3000, [0.4] * 3000
    # a 50 g object (0.49 N): 0.15 x weight .. 8 N instead of .. 1.96 N; log-uniform, so its median is the
    # geometric mean of the widened ends
    f = cover.forces(seeds, light)
    assert f.min() >= 0.15 * w(0.05) and f.max() <= 8.0 and f.max() > 7.9
    assert np.median(f) == pytest.approx(math.sqrt(0.15 * w(0.05) * 8.0), rel=0.05)
    # a 1.4 kg object (13.7 N): from 1 N instead of 2.06 N, up to 4 x weight
    f = cover.forces(seeds, heavy)
    assert f.min() >= 1.0 and f.min() < 1.05 and f.max() <= 4.0 * w(1.4)
    # a 0.4 kg object's range (0.59-15.7 N) already includes 1-8 N: the same forces as without cover
    np.testing.assert_allclose(cover.forces(seeds, middle), plain.forces(seeds, middle), rtol=1e-12)
    # each attempt keeps its own draw: the same seed sits at the same place in its object's range
    np.testing.assert_allclose(cover.forces([7], [0.05]), cover.forces([3, 7], [1.0, 0.05])[1:])


@pytest.mark.parametrize("kwargs", [dict(kind="log_uniform", low=0.15, high=4.0, cover=[1.0, 8.0]),
                                    dict(kind="fixed", low=1.0, per_weight=True, cover=[1.0, 8.0]),
                                    dict(kind="log_uniform", low=0.15, high=4.0, per_weight=True, cover=[8.0, 1.0]),
                                    dict(kind="log_uniform", low=0.15, high=4.0, per_weight=True, cover=[1.0])])
def test_cover_is_refused_where_it_cannot_widen_a_per_weight_range(kwargs):
    with pytest.raises(ValueError, match="HoldForce.cover"):
        HoldForce(**kwargs)


def test_force_draw_is_independent_of_the_grasp_perturbation_stream():
    # GraspPerturbation draws from default_rng([seed, attempt]); the force must not reuse that stream
    seeds = range(2000)
    u = HoldForce("uniform", 0.0 + 1e-9, 1.0).draw(seeds)
    noise = np.array([np.random.default_rng([GraspPerturbation().seed, s]).standard_normal(4)[0] for s in seeds])
    assert abs(np.corrcoef(u, noise)[0, 1]) < 0.1


@pytest.mark.parametrize(
    "kwargs", [dict(kind="normal"), dict(low=0.0), dict(kind="uniform", low=5.0), dict(kind="uniform", low=5, high=4)]
)
def test_invalid_distributions_are_refused(kwargs):
    with pytest.raises(ValueError):
        HoldForce(**kwargs)


def test_episode_config_takes_the_distribution_as_a_dict():
    # Hydra passes nested configs as mappings
    cfg = EpisodeConfig(hold_force_dist={"kind": "log_uniform", "low": 2.5, "high": 20.0})
    assert cfg.hold_force_dist == HoldForce("log_uniform", 2.5, 20.0)
    assert EpisodeConfig().hold_force_dist is None  # the default keeps the fixed 2.5 N hold


class _Pads:
    """A stand-in env that only reports fixed pad forces (what the servo reads)."""

    def __init__(self, forces):
        self.forces = torch.tensor(forces, dtype=torch.float32)

    def pad_forces(self):
        return self.forces


class _Cmd:
    g_stiffness = 1000.0


def test_servo_raises_the_weaker_pad_and_stops_at_the_squeeze_cap():
    cfg = EpisodeConfig(hold_force_dist=HoldForce("fixed", 10.0))
    w, force = torch.tensor([0.05, 0.05, 0.05]), torch.tensor([10.0, 10.0, 10.0])
    # (6, 8): weaker pad 4 N short -> width target closes by 2 x 0.8 x 4 N / (1000 N/m) = 6.4 mm
    # (1, 30): the weaker pad is 9 N short but the mean (15.5) may rise only to the 20 N cap -> 2 x 0.8 x 4.5 / 1000
    # (2, 40): mean 21 N is above the cap -> the grip opens by 2 x 0.8 x 1 / 1000, even though a pad reads 2 N
    base = _Pads([[6.0, 8.0], [1.0, 30.0], [2.0, 40.0]])
    new_w, settled = _squeeze_servo(base, _Cmd(), cfg, w, force)
    np.testing.assert_allclose((w - new_w).numpy(), [6.4e-3, 7.2e-3, -1.6e-3], rtol=1e-5)
    assert settled.tolist() == [False, False, False]
    # settled: the weaker pad within 5 % of the force, or the mean within 5 % of its cap
    _, settled = _squeeze_servo(_Pads([[9.6, 12.0], [1.0, 39.2], [5.0, 9.0]]), _Cmd(), cfg, w, force)
    assert settled.tolist() == [True, True, False]


def test_servo_step_is_clamped():
    # a lost object (0 N) closes the fingers at most force_servo_max_step per control step
    cfg = EpisodeConfig(hold_force_dist=HoldForce("fixed", 20.0))
    w = torch.tensor([0.05])
    new_w, _ = _squeeze_servo(_Pads([[0.0, 0.0]]), _Cmd(), cfg, w, torch.tensor([20.0]))
    assert float(w - new_w) == pytest.approx(cfg.force_servo_max_step)


def test_with_a_drawn_hold_the_validity_rule_is_judged_at_the_close_only():
    from maniskill_tactile import keys
    from maniskill_tactile.grasp.episode import _reject_reasons

    cfg = EpisodeConfig(hold_force_dist=HoldForce("log_uniform", 0.4, 12.0))
    # capture-time forces: a light hold let the object lean onto the right pad (left ~0 N) in attempt 0
    capture = {keys.PAD_FORCES: torch.tensor([[0.0, 1.6], [2.5, 2.5], [0.0, 0.0], [2.4, 2.6]])}
    reached = torch.tensor([True, False, False, True])
    close_forces = torch.tensor([[2.1, 2.3], [2.5, 0.1], [0.0, 0.0], [2.2, 2.0]])
    deformed = torch.tensor([[400, 380], [300, 0], [0, 0], [400, 50]])
    unstable = disturbed = torch.zeros(4, dtype=torch.bool)
    reasons = _reject_reasons(cfg, capture, unstable, disturbed, reached, deformed, close_forces)
    # 0: valid at the close -> kept, whatever the pads read after it; 1: one pad short of 2 N at the close;
    # 2: neither pad touched at the close; 3: a print of < 100 px at the close
    assert reasons == ["", keys.REJECT_ONE_FINGER, keys.REJECT_MISSED, keys.REJECT_NO_TACTILE]
    # without the close's readings (the fixed 2.5 N servo) the capture decides: attempt 0 is then one finger
    assert _reject_reasons(cfg, capture, unstable, disturbed, close_deformed=deformed)[0] == keys.REJECT_ONE_FINGER
