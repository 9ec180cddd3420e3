import json

from hypothesis import given, settings
from hypothesis import strategies as st

from specdenoise.split import read_split, split_views

counts = st.dictionaries(
    st.from_regex(r"[a-z]{1,8}", fullmatch=True), st.integers(1, 60), min_size=1, max_size=5
)


@settings(max_examples=60, deadline=None)
@given(counts, st.floats(0.05, 0.95), st.integers(0, 2**32 - 1))
def test_split_is_a_partition_by_view(view_counts, fraction, seed):
    split = split_views(view_counts, fraction, seed)
    assert split == split_views(view_counts, fraction, seed)  # deterministic
    for scene, count in view_counts.items():
        train, test = set(split[scene]["train"]), set(split[scene]["test"])
        assert not train & test
        assert len(train | test) == count
        if count >= 2:
            assert train and test


def test_default_ratio_matches_the_seed():
    split = split_views({"a": 700}, 0.3, 1)["a"]
    assert (len(split["train"]), len(split["test"])) == (490, 210)


def test_seed_changes_split():
    assert split_views({"a": 20}, 0.3, 1) != split_views({"a": 20}, 0.3, 2)


def test_cli_writes_split(tmp_path):
    from specdenoise.__main__ import main

    out = tmp_path / "split.json"
    assert (
        main(
            [
                "split",
                "--views",
                json.dumps({"s": 10}),
                "--test-fraction",
                "0.3",
                "--seed",
                "3",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert read_split(out) == split_views({"s": 10}, 0.3, 3)
