"""Campaign configuration, task list order, predicted cost and shards."""

from pathlib import Path

import pytest

from hpcfdem.campaign.tasks import (
    Task,
    build_tasks,
    campaign_from_dict,
    level_k,
    load_campaign,
    parse_shard,
    predicted_cost,
    shape_key,
    shard_tasks,
    subset_grains,
    task_list_digest,
)
from hpcfdem.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
PAPER_GRAINS = [("lbs82", f"g{i:02d}") for i in range(82)] + [
    ("frag46", f"f{i:02d}") for i in range(46)
]


def test_paper_campaign_is_1024_tasks():
    cfg = load_campaign(ROOT / "jobs" / "paper.toml")
    tasks = build_tasks(cfg, PAPER_GRAINS)
    assert len(tasks) == 1024
    assert {t.variant for t in tasks} == {"spherical", "cartesian"}
    assert {t.level for t in tasks} == {80, 320, 1280, 5120}
    assert [t.index for t in tasks] == list(range(1024))


def test_demo_campaign_is_24_tasks():
    cfg = load_campaign(ROOT / "jobs" / "demo.toml")
    assert [(g.dataset, g.count) for g in cfg.grains] == [("lbs82", 4), ("frag46", 2)]
    assert len(build_tasks(cfg, PAPER_GRAINS[:6])) == 6 * 2 * 2


def test_task_order_grain_variant_level():
    cfg = campaign_from_dict({"shape": {"levels": [80, 320, 1280]}})
    tasks = build_tasks(cfg, PAPER_GRAINS[:3])
    nv, nl = 2, 3
    for t in tasks:
        v = cfg.shape.variants.index(t.variant)
        lv = cfg.shape.levels.index(t.level)
        assert t.index == (t.grain_index * nv + v) * nl + lv


def test_unknown_key_and_bad_values_are_config_errors(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[shape]\nnmax = 15\nlevel = [80]\n')
    with pytest.raises(ConfigError, match=r"bad\.toml\.shape: unknown key\(s\) level"):
        load_campaign(bad)
    with pytest.raises(ConfigError, match="20\\*4\\^k"):
        campaign_from_dict({"shape": {"levels": [100]}})
    with pytest.raises(ConfigError, match="variants"):
        campaign_from_dict({"shape": {"variants": ["polar"]}})
    with pytest.raises(ConfigError, match="policy"):
        campaign_from_dict({"schedule": {"policy": "random"}})


def test_overrides_apply(tmp_path):
    cfg = load_campaign(ROOT / "jobs" / "demo.toml", ["shape.levels=[80]", "shape.nmax=8"])
    assert cfg.shape.levels == (80,) and cfg.shape.nmax == 8


def test_level_k():
    assert [level_k(n) for n in (80, 320, 1280, 5120)] == [1, 2, 3, 4]
    with pytest.raises(ValueError):
        level_k(20)


def test_predicted_cost_grows_with_level_and_cartesian_costs_more():
    cfg = campaign_from_dict({})
    costs = [predicted_cost(cfg, "cartesian", lv) for lv in (80, 320, 1280, 5120)]
    assert all(a < b for a, b in zip(costs, costs[1:], strict=False))
    # crush cost ∝ n_tri^1.5: the 5120 crush is ~8x the 1280 one
    c = cfg.cost
    shape = c.shape_cartesian_s
    r = (costs[3] - shape) / (costs[2] - shape)
    assert r == pytest.approx(8.0, rel=1e-9)
    assert predicted_cost(cfg, "cartesian", 320) > predicted_cost(cfg, "spherical", 320)
    shape_only = campaign_from_dict({"stage": "shape"})
    assert predicted_cost(shape_only, "cartesian", 5120) < costs[3] / 10


def test_shards_partition_the_tasks_by_whole_shape_keys():
    cfg = load_campaign(ROOT / "jobs" / "paper.toml")
    tasks = build_tasks(cfg, PAPER_GRAINS)
    shards = [shard_tasks(tasks, i, 4) for i in range(4)]
    idx = sorted(t.index for s in shards for t in s)
    assert idx == list(range(len(tasks)))
    owner = {}
    for i, s in enumerate(shards):
        for t in s:
            assert owner.setdefault(shape_key(t), i) == i
    loads = [sum(t.cost for t in s) for s in shards]
    biggest_key = max(sum(t.cost for t in tasks if shape_key(t) == k)
                      for k in {shape_key(t) for t in tasks})
    assert max(loads) - min(loads) <= biggest_key
    with pytest.raises(ConfigError):
        shard_tasks(tasks, 4, 4)


def test_parse_shard_and_digest():
    assert parse_shard("1/3") == (1, 3)
    for bad in ("3/3", "a/b", "1"):
        with pytest.raises(ConfigError):
            parse_shard(bad)
    cfg = campaign_from_dict({})
    a = build_tasks(cfg, PAPER_GRAINS[:2])
    b = build_tasks(campaign_from_dict({"shape": {"nmax": 10}}), PAPER_GRAINS[:2])
    assert task_list_digest(a) == task_list_digest(build_tasks(cfg, PAPER_GRAINS[:2]))
    assert task_list_digest(a) != task_list_digest(b)
    assert isinstance(a[0], Task)


def test_group_flag_marks_large_tasks():
    cfg = campaign_from_dict({"schedule": {"group_ranks": 2, "group_min_level": 1280}})
    tasks = build_tasks(cfg, PAPER_GRAINS[:1])
    assert {t.level for t in tasks if t.group} == {1280, 5120}


def test_subset_levels_run_a_seeded_subset_of_each_data_set():
    cfg = campaign_from_dict({"shape": {"levels": [80, 5120], "subset_levels": [5120],
                                        "subset_per_dataset": 8, "subset_seed": 3}})
    tasks = build_tasks(cfg, PAPER_GRAINS)
    fine = {t.grain_index for t in tasks if t.level == 5120}
    assert len(fine) == 16 and fine == subset_grains(cfg, PAPER_GRAINS)
    assert sum(1 for g in fine if g < 82) == 8          # 8 of lbs82, 8 of frag46
    assert len(tasks) == 128 * 2 + 16 * 2
    assert [t.index for t in tasks] == list(range(len(tasks)))
    assert {t.grain_index for t in tasks if t.level == 80} == set(range(128))
    # the draw is the seed's: the same seed the same grains, another seed others
    again = build_tasks(cfg, PAPER_GRAINS)
    assert task_list_digest(again) == task_list_digest(tasks)
    other = campaign_from_dict({"shape": {"levels": [80, 5120], "subset_levels": [5120],
                                          "subset_seed": 4}})
    assert subset_grains(other, PAPER_GRAINS) != fine
    with pytest.raises(ConfigError):
        campaign_from_dict({"shape": {"levels": [80], "subset_levels": [5120]}})
    with pytest.raises(ConfigError):
        campaign_from_dict({"shape": {"nmax": 6, "refit_degrees": [7]}})


def test_local_paper_campaign_is_800_tasks_coarse_first():
    cfg = load_campaign(ROOT / "jobs" / "paper_local.toml")
    tasks = build_tasks(cfg, PAPER_GRAINS)
    assert len(tasks) == 128 * 2 * 3 + 16 * 2
    assert cfg.schedule.order == "coarse_first"
