"""Layouts derive the representation that TASKS.md writes out by hand."""

import numpy as np
import pytest

from skoop.symmetry import (
    C2,
    K4,
    Axial,
    Custom,
    Field,
    Invariant,
    Joints,
    JointSymmetry,
    Named,
    ObservationLayout,
    Polar,
    Rep,
    SymmetryError,
    VelocityCommand,
    mirror_name,
)

LEGS = ("FL", "FR", "RL", "RR")
JOINTS = JointSymmetry.from_names([f"{leg}_{j}" for leg in LEGS for j in ("hip", "thigh", "calf")])


def stand_frame():
    j = Joints(JOINTS)
    return ObservationLayout(
        (
            Field("projected_gravity", Polar()),
            Field("projected_forward", Polar()),
            Field("commands", VelocityCommand(), (2.0, 2.0, 0.25)),
            Field("joint_pos", j),
            Field("joint_vel", j, 0.0),
            Field("last_action", j),
            Field("rear_clock", Named(("RL", "RR"))),
        ),
        "stand frame",
    )


def spec_frame_matrix():
    """The sagittal reflection of one 47-dim frame, entry by entry from TASKS.md."""
    m = np.zeros((47, 47))
    for off in (0, 3):  # polar vectors flip y
        m[off : off + 3, off : off + 3] = np.diag([1, -1, 1])
    m[6:9, 6:9] = np.diag([1, -1, -1])  # [v_x, v_y, w_z] -> [v_x, -v_y, -w_z]
    perm, signs = [3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8], [-1, 1, 1] * 4  # morpho-symm's quadruped table
    for off in (9, 21, 33):
        for i in range(12):
            m[off + i, off + perm[i]] = signs[i]
    m[45, 46] = m[46, 45] = 1  # rear-leg clocks swap
    return m


def test_stand_frame_matches_the_spec():
    frame = stand_frame()
    assert frame.dim == 47
    np.testing.assert_array_equal(frame.rep(C2).matrix(1), spec_frame_matrix())


def test_history_is_the_direct_sum_of_frames():
    hist = stand_frame().history(3)
    assert hist.dim == 141
    expected = np.kron(np.eye(3), spec_frame_matrix())
    np.testing.assert_array_equal(hist.rep(C2).matrix(1), expected)
    assert hist.field_at(0).name == "projected_gravity@t-2"
    assert hist.field_at(140).name == "rear_clock@t-0"
    assert hist.slice("joint_pos@t-0") == slice(94 + 9, 94 + 21)
    np.testing.assert_array_equal(hist.scales()[94 + 6 : 94 + 9], [2.0, 2.0, 0.25])
    assert np.all(hist.scales()[94 + 21 : 94 + 33] == 0.0)


def test_contact_flags_swap_mirrored_bodies():
    bodies = (
        "base",
        "FR_thigh",
        "FL_thigh",
        "FR_calf",
        "FL_calf",
        "FR_foot",
        "FL_foot",
        "RL_calf",
        "RR_calf",
        "RL_thigh",
        "RR_thigh",
    )
    layout = ObservationLayout((Field("contacts", Named(bodies)),))
    m = layout.rep(C2).matrix(1)
    x = np.arange(11.0)
    np.testing.assert_array_equal(m @ x, [0, 2, 1, 4, 3, 6, 5, 8, 7, 10, 9])


def test_k4_layout():
    layout = ObservationLayout(
        (
            Field("v", Polar()),
            Field("w", Axial()),
            Field("cmd", VelocityCommand()),
            Field("q", Joints(JOINTS)),
            Field("mass", Invariant(2)),
            Field("friction", Named(LEGS)),
        )
    )
    rep = layout.rep(K4)
    t = K4.element("transversal")
    np.testing.assert_array_equal(np.diag(rep.matrix(t))[:9], [-1, 1, 1, 1, -1, -1, -1, 1, -1])
    np.testing.assert_array_equal(
        rep.act(t, np.arange(rep.dim, dtype=float))[-4:], [rep.dim - 2, rep.dim - 1, rep.dim - 4, rep.dim - 3]
    )
    # the pseudo-vector rule: axial = det(R) R w for both reflections and their product
    for e in K4.elements:
        r = rep.matrix(e)[:3, :3]
        np.testing.assert_array_equal(rep.matrix(e)[3:6, 3:6], np.linalg.det(r) * r)


def test_mirror_names():
    assert mirror_name("FL_thigh", "sagittal") == "FR_thigh"
    assert mirror_name("RR_foot", "transversal") == "FR_foot"
    assert mirror_name("door_right", "sagittal") == "door_left"
    assert mirror_name("base", "sagittal") == "base"


def test_custom_kind():
    layout = ObservationLayout((Field("phase", Custom({"sagittal": ((1, 0), (-1.0, -1.0))})),))
    np.testing.assert_array_equal(layout.rep(C2).matrix(1), [[0, -1], [-1, 0]])


@pytest.mark.parametrize(
    "make, match",
    [
        (lambda: ObservationLayout((Field("a", Polar()), Field("a", Polar()))), "repeats"),
        (lambda: ObservationLayout(()), "no fields"),
        (lambda: ObservationLayout((Field("clock", Named(("RL", "RR"))),)).rep(K4), "field 'clock'.*'FL'"),
        (lambda: ObservationLayout((Field("x", Custom({"sagittal": ((0, 1), (1.0, 1.0))})),)).rep(K4), "transversal"),
        (lambda: ObservationLayout((Field("s", Named(("FL", "FR", "RL"))),)).rep(C2), "'RL' mirrors to 'RR'"),
        (
            lambda: ObservationLayout((Field("bad", Custom({"sagittal": ((1, 2, 0), (1.0, 1.0, 1.0))})),)).rep(C2),
            "twice",
        ),
        (lambda: Field("c", VelocityCommand(), (1.0, 2.0)), "scales"),
        (lambda: stand_frame().history(0), "frame"),
        (lambda: JointSymmetry.from_names(["FL_hip", "FR_hip", "RL_hip"]), "RR_hip"),
        (lambda: mirror_name("x", "vertical"), "vertical"),
    ],
)
def test_wrong_declarations_raise(make, match):
    with pytest.raises(SymmetryError, match=match):
        make()


def test_unknown_field_name():
    with pytest.raises(KeyError, match="joint_pos"):
        ObservationLayout((Field("a", Polar()),)).slice("joint_pos")
    with pytest.raises(IndexError):
        stand_frame().field_at(47)


def test_joint_symmetry_from_names_matches_morphosymm_tables():
    perm, signs = JOINTS.action("sagittal")
    assert perm == (3, 4, 5, 0, 1, 2, 9, 10, 11, 6, 7, 8) and signs == (-1, 1, 1) * 4
    perm, signs = JOINTS.action("transversal")
    assert perm == (6, 7, 8, 9, 10, 11, 0, 1, 2, 3, 4, 5) and signs == (1, -1, -1) * 4
    assert isinstance(JOINTS.rep(K4), Rep)
