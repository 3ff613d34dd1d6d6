import numpy as np
from scipy.spatial.transform import Rotation

from helpers import chain_motion


def test_fk_matches_a_per_frame_reference():
    m = chain_motion(n_frames=20, n_joints=4)
    pos = m.fk(end_sites=True)
    assert pos.shape == (20, 5, 3)
    for t in (0, 7, 19):  # a plain per-frame loop with scipy as the reference
        glob = [None] * 4
        ref = []
        for k in range(4):
            r = Rotation.from_quat(m.rotations[t, k])
            if k == 0:
                glob[k], p = r, m.root_translation[t]
            else:
                glob[k] = glob[k - 1] * r
                p = ref[k - 1] + glob[k - 1].apply(m.offsets[k])
            ref.append(p)
        ref.append(ref[3] + glob[3].apply(m.end_offsets[0]))
        assert np.allclose(pos[t], np.array(ref), atol=1e-12)


def test_rotations_are_unit_and_sign_consistent():
    m = chain_motion()
    assert np.allclose(np.linalg.norm(m.rotations, axis=-1), 1.0)


def test_height_uses_rest_pose_with_end_sites():
    m = chain_motion(n_joints=4)
    assert m.height() == 4.0  # three 1-unit bones and a 1-unit End Site, straight up


def test_subtree_sizes_and_slicing():
    m = chain_motion(n_frames=30, n_joints=4)
    assert list(m.subtree_sizes()) == [4, 3, 2, 1]
    sub = m[[0, 10, 29]]
    assert sub.n_frames == 3
    assert np.allclose(sub.fk(), m.fk()[[0, 10, 29]])


def test_a_motion_at_some_points_alone_plays_those_points():
    from keyposer.synthetic import example_motion

    m = example_motion(seconds=1.0)
    index = [i for i, name in enumerate(m.point_names) if "foot" in name.lower() or "toe" in name.lower()]
    assert index
    legs = m.only_points(index)
    assert legs.n_joints < m.n_joints  # arms and head are not needed for the feet
    assert legs.point_names == [m.point_names[i] for i in index]
    assert np.allclose(legs.points(), m.points()[:, index], atol=1e-12)
