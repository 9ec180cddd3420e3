from specdenoise.seeds import seed_for


def test_seeds_are_distinct_per_job_and_reproducible():
    seeds = {seed_for(1, "noisy", "s", v, spp, 0) for v in range(10) for spp in (16, 64)}
    seeds |= {seed_for(1, "reference_a", "s", v) for v in range(10)}
    assert len(seeds) == 30
    assert seed_for(1, "noisy", "s", 0, 16, 0) == seed_for(1, "noisy", "s", 0, 16, 0)
    assert seed_for(1, "noisy", "s", 0, 16, 0) != seed_for(2, "noisy", "s", 0, 16, 0)
    assert all(0 <= s < 2**32 for s in seeds)
