import numpy as np

from decoder.render import meshes


def test_uv_sphere_normals_point_outward():
    d, _, tri = meshes.uv_sphere(24, 16)
    n = meshes.vertex_normals(d.astype(np.float32), tri)
    ok = np.linalg.norm(d, axis=1) > 0.99
    assert np.all((n[ok] * d[ok]).sum(1) > 0.95)


def test_front_bias_puts_more_meridians_in_front():
    d, _, _ = meshes.uv_sphere(40, 4, front_bias=0.5)
    eq = d[2 * 41:3 * 41]             # the equator
    front = np.sum(eq[:, 2] > 0.7)
    back = np.sum(eq[:, 2] < -0.7)
    assert front > 1.5 * back


def test_fast_normals_match_the_reference_computation():
    d, _, tri = meshes.uv_sphere(20, 12)
    p = (d * (3.0, 1.0, 2.0)).astype(np.float32)
    fast = meshes.FastNormals(tri, len(p))(p)
    ref = meshes.vertex_normals(p, tri)
    assert np.allclose(fast, ref, atol=1e-4)


def test_marker_skin_moves_only_the_skin_near_a_moved_marker():
    rng = np.random.default_rng(3)
    v = np.concatenate([rng.uniform(-6, 6, (50, 3)), rng.uniform(-100, 100, (500, 3))])
    m0 = np.array([[0.0, 0, 0], [60.0, 0, 0]])
    skin = meshes.MarkerSkin(v, m0, sigma=10.0, falloff=15.0)
    assert np.allclose(skin(m0), v, atol=1e-4)
    m = m0.copy()
    m[0, 1] += 5.0
    moved = skin(m) - v
    d0 = np.linalg.norm(v - m0[0], axis=1)
    near, far = d0 < 8, d0 > 80
    assert near.any() and far.any()
    assert np.all(moved[near, 1] > 2.0)
    assert np.all(np.abs(moved[far]) < 0.05)


def test_marker_skin_does_not_bleed_across_the_mouth_slit():
    v = np.array([[0.0, 1.0, 0.0], [0.0, -1.0, 0.0]])
    m0 = np.array([[0.0, 2.0, 0.0], [0.0, -2.0, 0.0]])
    skin = meshes.MarkerSkin(v, m0, sigma=10.0, vertex_side=np.array([1.0, -1.0]),
                             marker_side=np.array([1.0, -1.0]))
    m = m0 + [[0, 0, 0], [0, -10.0, 0]]            # the lower lip drops
    out = skin(m)
    assert abs(out[0, 1] - 1.0) < 1e-4              # the upper lip stays
    assert out[1, 1] < -10.0                        # the lower lip follows


def test_capsule_template_has_both_ends_and_a_closed_surface():
    d, tri = meshes.capsule_template(12, 3)
    assert set(np.unique(d[:, 3])) == {0.0, 1.0}
    assert np.allclose(np.linalg.norm(d[:, :3], axis=1), 1.0, atol=1e-5)
    assert tri.max() < len(d)
