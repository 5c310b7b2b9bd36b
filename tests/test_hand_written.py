"""The hand-written part of a results page survives ``sb3-mapf benchmark --results``."""

from sb3_mapf.benchmark.hand_written import MARKER, keep_hand_written


def test_a_page_without_the_marker_is_replaced_whole():
    assert keep_hand_written("# new\n", None) == "# new\n"
    assert keep_hand_written("# new\n", "# old\n\nnotes without a marker\n") == "# new\n"


def test_everything_from_the_marker_on_is_kept_after_the_new_tables():
    old = f"# old\n| a |\n\n{MARKER}\n## Notes\nby hand\n\n## More\nalso by hand\n"
    assert keep_hand_written("# new\n| b |\n\n\n", old) == (
        f"# new\n| b |\n\n{MARKER}\n## Notes\nby hand\n\n## More\nalso by hand\n"
    )


def test_the_marker_must_be_a_line_of_its_own():
    quoted = f"# old\nthe marker is `{MARKER}`, quoted\n"
    assert keep_hand_written("# new\n", quoted) == "# new\n"
    indented = f"# old\n   {MARKER}  \nkept\n"
    assert keep_hand_written("# new\n", indented) == f"# new\n\n   {MARKER}  \nkept\n"
