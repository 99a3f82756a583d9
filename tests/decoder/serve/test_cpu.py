"""decoder.serve.cpu: what the box allows (a cgroup's quota) and what cueing costs (before any cued picture)."""

from __future__ import annotations

from decoder.serve.cpu import CpuBudget, cgroup_quota, write_cost_per_pixel


def test_the_tightest_quota_on_the_processs_v1_cgroup_path_is_read(tmp_path):
    cg = tmp_path / "cgroup.txt"
    cg.write_text("1:cpu:/box/serve\n0::/\n")
    for d, q in (("cpu/box", 50000), ("cpu/box/serve", 25000)):
        (tmp_path / d).mkdir(parents=True)
        (tmp_path / d / "cpu.cfs_quota_us").write_text(str(q))
        (tmp_path / d / "cpu.cfs_period_us").write_text("100000")
    assert cgroup_quota(str(cg), tmp_path) == 0.25
    cg.write_text("1:cpu:/\n")
    assert cgroup_quota(str(cg), tmp_path) is None


def test_before_any_cued_picture_the_measured_writing_cost_scaled_to_the_picture_says_cueing_is_short():
    b = CpuBudget(quota=lambda: 0.25, idle=lambda: None)
    b.sample()
    assert b.short() is None                        # nothing known of what cueing costs
    b.write_per_px = write_cost_per_pixel(size=(320, 180), frames=2)
    assert b.write_per_px > 0
    b.pixels, b.fps = 1920 * 1080, 25.0
    b.write_per_px = 40e-3 / b.pixels               # 40 ms a 1080 picture: a core at 25 fps
    assert "the box gives about 0.25" in b.short()
    b.pixels = 320 * 240                            # 0.9 ms a picture: 0.02 of a core
    assert b.short() is None
