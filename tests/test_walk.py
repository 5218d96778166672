"""Walk timing and support-polygon geometry (eq. 21, double support box and hull)."""

import numpy as np
import pytest

from workbench.model.walk import (
    Footprint,
    convex_hull,
    distance_outside,
    straight_walk,
    turning_walk,
)


def test_paper_forward_timing_and_footprints():
    w = straight_walk()
    assert w.duration == pytest.approx(11.0)
    assert w.n_steps == 9  # 8 forward steps and the closing step
    xs = [f.x for f in w.footprints]
    np.testing.assert_allclose(xs, [0, 0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2, 1.4, 1.6, 1.6], atol=1e-12)
    assert w.footprints[1].side == "left" and w.footprints[1].y == pytest.approx(0.095)
    assert w.phase(0.5).kind == "ds" and w.phase(0.95).kind == "ds"
    ss = w.phase(1.2)
    assert ss.kind == "ss" and ss.feet[0] == w.footprints[1]
    assert (ss.t_start, ss.t_end) == pytest.approx((1.0, 1.8))
    assert w.phase(1.85).feet == (w.footprints[1], w.footprints[2])
    assert w.phase(10.5).kind == "ds" and w.phase(10.5).feet == w.footprints[-2:]


@pytest.mark.parametrize("yaw", [0.0, 0.3, -0.7, np.pi / 2])
def test_rotated_foot_constraint_points_just_inside_and_outside(yaw):
    f = Footprint(0.3, -0.1, yaw, "right")
    w = turning_walk(1, 0.2, 0.19)
    w = type(w)((Footprint(0, 0.3, 0, "left"), f, Footprint(0.2, 0.4, 0, "left")),
                t_init=0.5, t_ds=0.1, t_ss=0.8, t_final=1.0, foot_length=0.19, foot_width=0.095)
    t_ss = 0.5 + 0.1 + 0.4  # in the single support of step 1, stance f
    R = f.rotation()
    eps = 1e-4
    for local, inside in [((0.095 - eps, 0), True), ((0.095 + eps, 0), False),
                          ((0, 0.0475 - eps), True), ((0, -0.0475 - eps), False),
                          ((-0.095 + eps, 0.0475 - eps), True), ((0.05, 0.0475 + eps), False)]:
        p = f.center + R @ np.array(local)
        for mode in ("box", "hull"):
            c = w.constraints([t_ss], mode)
            assert (c.violation(p[None])[0] == 0) == inside, (local, mode)
        # the exact distance agrees
        d = w.violation([t_ss], p[None])[0]
        assert (d == 0) == inside and (inside or d == pytest.approx(eps, rel=1e-6))


def test_double_support_box_contains_hull_and_hull_is_exact():
    w = turning_walk(4, 0.25, 0.2, 0.3)
    t = w.step_start(3) + 0.05  # a double support with two rotated feet
    assert w.phase(t).kind == "ds"
    box, hull = w.support_polygon(t, "box"), w.support_polygon(t, "hull")
    corners = np.vstack([f.corners(w.foot_length, w.foot_width) for f in w.phase(t).feet])
    # every corner is on or inside the hull, and every hull vertex is a foot corner
    assert np.all(distance_outside(corners, hull) < 1e-12)
    assert all(np.min(np.linalg.norm(corners - v, axis=1)) < 1e-9 for v in hull)
    assert np.all(distance_outside(hull, box) < 1e-12)
    # a point in the box corner between the feet is outside the hull
    def area(v):
        return 0.5 * abs(np.dot(v[:, 0], np.roll(v[:, 1], 1))
                         - np.dot(v[:, 1], np.roll(v[:, 0], 1)))
    assert area(hull) < area(box)
    c_hull = w.constraints([t], "hull")
    rng = np.random.default_rng(0)
    pts = rng.uniform(box.min(0), box.max(0), (400, 2))
    rows = c_hull.a[0] @ pts.T <= c_hull.ub[0][:, None] + 1e-12
    np.testing.assert_array_equal(rows.all(axis=0), distance_outside(pts, hull) == 0)


def test_convex_hull_of_square_points():
    pts = np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]])
    h = convex_hull(pts)
    assert len(h) == 4
    # counter-clockwise: positive signed area
    s = 0.5 * np.sum(h[:, 0] * np.roll(h[:, 1], -1) - np.roll(h[:, 0], -1) * h[:, 1])
    assert s == pytest.approx(1.0)


def test_turning_walk_turns_and_closes_with_feet_together():
    w = turning_walk(6, 0.2, 0.19, 0.1)
    assert w.footprints[-1].yaw == pytest.approx(0.6)
    a, b = w.footprints[-2], w.footprints[-1]
    assert a.yaw == b.yaw and np.linalg.norm(a.center - b.center) == pytest.approx(0.19)
    assert a.side != b.side


def test_overlapping_feet_are_refused():
    from workbench.model.walk import Walk, rectangles_overlap

    a = Footprint(0, 0, 0).corners(0.2, 0.1)
    assert rectangles_overlap(a, Footprint(0.1, 0.05, 0.3).corners(0.2, 0.1))
    assert not rectangles_overlap(a, Footprint(0.0, 0.1 + 1e-6, 0.0).corners(0.2, 0.1))
    # rotated 45 deg, corner-to-corner: bounding boxes overlap but the feet do not
    assert not rectangles_overlap(a, Footprint(0.19, 0.12, np.pi / 4).corners(0.2, 0.1))
    feet = (Footprint(0, -0.05, 0, "right"), Footprint(0, 0.05, 0, "left"),
            Footprint(0.1, 0.0, 0, "right"))
    with pytest.raises(ValueError, match="overlap"):
        Walk(feet, foot_length=0.19, foot_width=0.095)
