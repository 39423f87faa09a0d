"""The flag table (sdt_pipeline.flags.FLAGS): one record per word, the rules derived from it."""

from __future__ import annotations

from sdt_pipeline import flags


def test_each_word_is_one_record_with_known_values():
    words = [f.word for f in flags.FLAGS]
    assert len(set(words)) == len(words)
    for f in flags.FLAGS:
        assert f.level in ("frame", "speed"), f
        assert f.severity in ("warning", "info", "informative"), f
        assert f.kinds and set(f.kinds) <= set(flags.BOTH), f
        assert set(f.excludes_frame) <= set(f.kinds), f  # a rule only for a kind it is set on
        assert set(f.excludes_speed) <= set(f.kinds), f
        assert f.meaning and flags.SEPARATOR not in f.word, f
        if f.level == "speed":  # the frame-only rules
            assert not (f.excludes_frame or f.carried or f.lost), f


def test_the_derived_names_follow_the_records():
    by_word = {f.word: f for f in flags.FLAGS}
    frame_words = [*flags.FRAME_FLAGS, *flags.DROP_FRAME_FLAGS]
    assert frame_words == [f.word for f in flags.FLAGS if f.level == "frame"]
    assert list(flags.RPM_FLAGS) == [f.word for f in flags.FLAGS if f.level == "speed"]
    for word in flags.EXCLUDED_FLAGS:
        assert "bead" in by_word[word].excludes_speed
    for word in flags.DROP_EXCLUDED_FLAGS:
        assert "drop" in by_word[word].excludes_speed
    # a frame a bead cannot use, a drop cannot use either; a lost frame is never used
    assert set(flags.UNUSABLE_FRAME_FLAGS) <= set(flags.DROP_UNUSABLE_FRAME_FLAGS)
    assert set(flags.LOST_FRAME_FLAGS) <= set(flags.UNUSABLE_FRAME_FLAGS)
    # a speed left out is never one that only informs
    assert not set(flags.EXCLUDED_FLAGS + flags.DROP_EXCLUDED_FLAGS) & set(flags.NEUTRAL_FLAGS)
    assert set(flags.INFORMATIVE_FLAGS) <= set(flags.NEUTRAL_FLAGS)
    # a carried frame flag reaches a speed: it must say what it does there
    assert set(flags.CARRIED_FRAME_FLAGS).isdisjoint(flags.UNUSABLE_FRAME_FLAGS)
    assert flags.excluded("transient;saturated;multiple") == ["multiple", "saturated"]
