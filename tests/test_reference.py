"""CP reference of Sec. 3.5: starts at rest, ends at the final feet midpoint, keeps its ZMP
inside the support, and obeys eq. (8) piece by piece."""

import numpy as np
import pytest

from workbench.model.dynamics import omega_of, propagate
from workbench.model.reference import CPReference
from workbench.model.walk import straight_walk, turning_walk

OMEGA = omega_of(9.81, 0.8)


@pytest.mark.parametrize("preview", [3, "all"])
@pytest.mark.parametrize("walk", [straight_walk(), turning_walk(6, 0.2, 0.19, 0.15)],
                         ids=["straight", "turning"])
def test_reference_starts_at_rest_and_ends_at_final_midpoint(walk, preview):
    ref = CPReference(walk, OMEGA, preview)
    rest = 0.5 * (walk.footprints[0].center + walk.footprints[1].center)
    np.testing.assert_allclose(ref.xi([0.0])[0], rest, atol=1e-15)
    final = 0.5 * (walk.footprints[-1].center + walk.footprints[-2].center)
    np.testing.assert_allclose(ref.xi([walk.duration])[0], final, atol=1e-12)
    np.testing.assert_allclose(ref.zmp([walk.duration])[0], final, atol=1e-12)


@pytest.mark.parametrize("preview", [3, "all"])
def test_reference_zmp_lies_inside_true_support(preview):
    walk = straight_walk()
    ref = CPReference(walk, OMEGA, preview)
    ts = np.arange(0, walk.duration, 0.001)
    assert walk.violation(ts, ref.zmp(ts)).max() == 0.0
    # and the ZMP sits at the stance-foot centre during single support (Sec. 3.5)
    for k in range(1, walk.n_steps + 1):
        t = walk.step_start(k) + walk.t_ds + 0.3
        np.testing.assert_allclose(ref.zmp([t])[0], walk.footprints[k].center)


def test_reference_obeys_cp_dynamics_segment_by_segment():
    # propagate eq. (8) from the start of each segment with the reference ZMP (eq. 22)
    walk = straight_walk()
    ref = CPReference(walk, OMEGA, "all")
    for j in range(ref.n_segments - 1):
        t0, T = ref.seg_start[j], ref.seg_len[j]
        ts = t0 + np.linspace(0, T, 7)[1:-1]
        xi0 = ref.xi([t0])[0]
        _, xi = propagate(OMEGA, xi0, xi0, ref.zmp([t0])[0], (ts - t0)[:, None])
        np.testing.assert_allclose(ref.xi(ts), xi, atol=1e-12)


def test_reference_is_continuous_inside_its_preview_window():
    walk = straight_walk()
    ref = CPReference(walk, OMEGA, 3)
    t_now = 2.0  # in step 2; the window previews steps 3, 4, 5
    for k in (3, 4):
        tb = walk.step_start(k)
        a, b = ref.xi([tb - 1e-9, tb + 1e-9], t_now=t_now)
        np.testing.assert_allclose(a, b, atol=1e-8)
    # past the last previewed footprint the reference stops at that footprint's centre
    late = ref.xi([walk.step_start(5) + 0.5], t_now=t_now)[0]
    np.testing.assert_allclose(late, walk.footprints[5].center)


def test_three_footprint_preview_is_close_to_full_preview():
    walk = straight_walk()
    ts = np.arange(0, walk.duration, 0.001)
    d = np.abs(CPReference(walk, OMEGA, 3).xi(ts) - CPReference(walk, OMEGA, "all").xi(ts))
    assert 0 < d.max() < 1e-3  # "the deviation ... is marginal"
