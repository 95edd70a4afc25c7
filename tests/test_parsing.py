import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from taric.perception.parsing import ParseResult, parse_phrases, parse_score_lists, parse_scores
from taric.types import Phrases

PYRAMID = {"coarse": 6, "mid": 24, "fine": 96}
FAST = settings(max_examples=200, deadline=None, database=None, derandomize=True)  # reproducible, no files


def accepted(text: object, n: int) -> np.ndarray:
    result = parse_scores(text, n)
    assert result.ok, result.reason
    assert result.value is not None
    return result.value


def rejected(text: object, n: int) -> str:
    result = parse_scores(text, n)
    assert not result.ok and result.value is None, result
    assert result.reason
    return result.reason


def scale_rule(raw: list[float]) -> list[float]:
    """The documented rule, written out independently of the module."""
    peak = max(raw)
    scale = 1.0 if peak <= 1.0 else 10.0 if peak <= 10.0 else 100.0
    return [value / scale for value in raw]


# -- ParseResult -------------------------------------------------------------------------------


def test_parse_result_holds_exactly_one_of_value_and_reason() -> None:
    assert ParseResult(np.zeros(2), None).ok
    assert not ParseResult(None, "empty reply").ok
    with pytest.raises(ValueError, match="exactly one"):
        ParseResult(None, None)
    with pytest.raises(ValueError, match="exactly one"):
        ParseResult(np.zeros(2), "refusal")


# -- where the JSON is -------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "note"),
    [
        ("[0.1, 0.9, 0.5]", None),
        ("Sure! Here are the scores: [0.1, 0.9, 0.5] Hope this helps", "JSON in prose"),
        ('```json\n{"scores": [0.1, 0.9, 0.5]}\n```', "code fence"),
        ("```\n[0.1, 0.9, 0.5]\n```", "code fence"),
        ("Scores:\n```json\n[0.1, 0.9, 0.5]", "code fence"),  # truncated before the closing fence
        ("```[0.1, 0.9, 0.5]```", "code fence"),
        ("<think>tile 2 looks like [1, 1, 1]</think>\n[0.1, 0.9, 0.5]", "reasoning block removed"),
    ],
)
def test_json_is_found_in_prose_and_fences(text: str, note: str | None) -> None:
    result = parse_scores(text, 3)
    assert result.ok, result.reason
    np.testing.assert_array_equal(result.value, [0.1, 0.9, 0.5])
    if note is not None:
        assert note in result.notes


def test_the_candidate_that_validates_wins() -> None:
    text = "The format is [0, 0] but the answer is [0.2, 0.9, 0.4]; tile [2] is best."
    np.testing.assert_array_equal(accepted(text, 3), [0.2, 0.9, 0.4])
    fenced = "```json\n[0.5, 0.5]\n```\n```json\n[0.1, 0.2, 0.3]\n```"
    np.testing.assert_array_equal(accepted(fenced, 3), [0.1, 0.2, 0.3])


def test_a_failing_reply_reports_the_largest_candidate() -> None:
    assert rejected("Format: [0, 0]. Scores: [0.1, 0.2, NaN, 0.4]", 4) == "score 3 is NaN"


# -- repairs -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "note"),
    [
        ("[0.1, 0.2,]", "trailing comma"),
        ('{"scores": [0.1, 0.2,],}', "trailing comma"),
        ("{'scores': [0.1, 0.2]}", "single quotes"),
        ('["0.1", "0.2"]', "numbers as strings"),
        ('["10%", "20%"]', "percent strings"),
        ("[0.1, // tile 1\n 0.2, /* tile 2 */]", "comments"),
        ('{"url": "http://x/*y*/", "scores": [0.1, 0.2]} // done', "JSON in prose"),
    ],
)
def test_repairs_are_noted(text: str, note: str) -> None:
    result = parse_scores(text, 2)
    assert result.ok, result.reason
    np.testing.assert_allclose(result.value, [0.1, 0.2], rtol=0, atol=1e-12)
    assert note in result.notes


def test_string_contents_are_not_repaired() -> None:
    result = parse_phrases('{"goal": "gate [north,]", "exploration": "road, then lawn,}"}')
    assert result.value == Phrases(goal="gate [north,]", exploration="road, then lawn,}")


def test_python_literal_with_json_words() -> None:
    result = parse_phrases("{'goal': 'the king\\'s gate', 'exploration': null, 'sure': true}")
    assert result.ok, result.reason
    assert result.value.goal == "the king's gate"


def test_mixed_percent_and_plain_scores_are_rejected() -> None:
    assert rejected('["70%", 0.5]', 2) == "mixed percent and plain scores"
    assert rejected('["170%", "50%"]', 2) == "percent scores exceed 100%"


# -- containers --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text",
    [
        "[0.2, 0.9, 0.4]",
        '{"scores": [0.2, 0.9, 0.4]}',
        '{"reasoning": "tile 2 shows the door", "relevance": [0.2, 0.9, 0.4]}',
        '{"answer": {"tile_scores": [0.2, 0.9, 0.4]}}',
        '{"1": 0.2, "2": 0.9, "3": 0.4}',
        '{"0": 0.2, "1": 0.9, "2": 0.4}',
        '{"tile 3": 0.4, "tile 1": 0.2, "tile 2": 0.9}',
        '{"1": {"score": 0.2}, "2": {"score": 0.9}, "3": {"score": 0.4}}',
        '[{"tile": 3, "score": 0.4}, {"tile": 1, "score": 0.2}, {"tile": 2, "score": 0.9}]',
        '[{"sector": 0, "traversability": 0.2}, {"sector": 1, "traversability": 0.9}, '
        '{"sector": 2, "traversability": 0.4}]',
        '[{"id": "2", "value": 0.9}, {"id": "1", "value": 0.2}, {"id": "3", "value": 0.4}]',
        '[{"index": 1.0, "score": 0.2}, {"index": 2.0, "score": 0.9}, {"index": 3.0, "score": 0.4}]',
        '[{"score": 0.2}, {"score": 0.9}, {"score": 0.4}]',
        "[[1, 0.2], [2, 0.9], [3, 0.4]]",
        "[[0.2, 0.9, 0.4]]",
        '{"1": 0.2, "2": 0.9, "3": 0.4, "note": "tile 2 is best"}',
    ],
)
def test_score_containers(text: str) -> None:
    np.testing.assert_array_equal(accepted(text, 3), [0.2, 0.9, 0.4])


def test_grid_rows_are_flattened_row_major() -> None:
    result = parse_scores('{"scores": [[0.1, 0.2, 0.3], [0.4, 0.5, 0.6]]}', 6)
    np.testing.assert_array_equal(result.value, [0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    assert "rows flattened (row-major)" in result.notes


def test_indexed_replies_are_reordered_and_extras_dropped() -> None:
    result = parse_scores('{"2": 0.9, "1": 0.2, "3": 0.4, "4": 1.0}', 3)
    np.testing.assert_array_equal(result.value, [0.2, 0.9, 0.4])
    assert result.notes == ("index keys (1-based)", "kept indices 1..3, dropped 1", "reordered by index")
    zero_based = parse_scores('[{"tile": 0, "score": 0.2}, {"tile": 1, "score": 0.9}]', 1)
    np.testing.assert_array_equal(zero_based.value, [0.2])
    assert "list of objects (0-based)" in zero_based.notes


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ('{"1": 0.2, "2": 0.9}', "expected 3 scores, got 2"),
        ('{"1": 0.2, "2": 0.9, "4": 0.1}', "missing index 3"),
        (
            '[{"tile": 1, "score": 0.2}, {"tile": 1, "score": 0.9}, {"tile": 2, "score": 0.1}]',
            "duplicate index 1",
        ),
        (
            '[{"tile": 1, "score": 0.2}, {"score": 0.9}, {"tile": 3, "score": 0.1}]',
            "some objects have no usable index",
        ),
        (
            '[{"tile": 1, "score": 0.2}, {"tile": 2}, {"tile": 3, "score": 0.1}]',
            "object 2 has no score field",
        ),
        ('{"left": 0.2, "ahead": 0.9, "right": 0.4}', "no list of scores in the JSON object"),
        ("{}", "empty JSON object"),
        ("[[0.1, 0.2], [0.3, 0.4]]", "expected 3 scores, got 2 nested lists"),
    ],
)
def test_container_rejections(text: str, reason: str) -> None:
    assert rejected(text, 3) == reason


# -- scales, counts, bad entries ---------------------------------------------------------------


@pytest.mark.parametrize(
    ("raw", "expected", "note"),
    [
        ([0.0, 0.5, 1.0], [0.0, 0.5, 1.0], None),
        ([0, 1, 1], [0.0, 1.0, 1.0], None),  # all-integer 0/1 is on 0-1
        ([2, 7, 10], [0.2, 0.7, 1.0], "scale 0-10 -> 0-1"),
        ([0.5, 1.5, 3], [0.05, 0.15, 0.3], "scale 0-10 -> 0-1"),
        ([20, 70, 100], [0.2, 0.7, 1.0], "scale 0-100 -> 0-1"),
        ([5, 11, 0], [0.05, 0.11, 0.0], "scale 0-100 -> 0-1"),
    ],
)
def test_scale_rule(raw: list[float], expected: list[float], note: str | None) -> None:
    result = parse_scores(json.dumps(raw), 3)
    np.testing.assert_allclose(result.value, expected, rtol=0, atol=1e-12)
    assert result.value.dtype == np.float64
    if note is not None:
        assert note in result.notes


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("[10, 200, 30]", "scores exceed 100: cannot infer scale"),
        ("[0.1, -0.2, 0.3]", "score 2 is negative"),
        ("[0.1, 0.2]", "expected 3 scores, got 2"),
        ("[0.1, 0.2, 0.3, 0.4]", "expected 3 scores, got 4"),
        ("[0.1, NaN, 0.3]", "score 2 is NaN"),
        ("[0.1, 0.2, Infinity]", "score 3 is infinite"),
        ("[-Infinity, 0.2, 0.3]", "score 1 is infinite"),
        ("[0.1, null, 0.3]", "score 2 is null"),
        ('[0.1, 0.2, "nan"]', "score 3 is NaN"),
        ("[0.1, true, 0.3]", "score 2 is a boolean"),
        ("[false, 0.2, 0.3]", "score 1 is a boolean"),
        ('[0.1, "high", 0.3]', "score 2 is not a number (str)"),
        ("[0.1, [0.2], 0.3]", "score 2 is not a number (list)"),
        ('{"1": 0.1, "2": NaN, "3": 0.3}', "score 2 is NaN"),
        ('{"0": 0.1, "1": null, "2": 0.3}', "score 1 is null"),
        ("[0.1, 1e999, 0.3]", "score 2 is infinite"),
        (f"[0.1, {10**400}, 0.3]", "score 2 is too large"),
    ],
)
def test_bad_scores_are_rejected_with_a_reason(text: str, reason: str) -> None:
    assert rejected(text, 3) == reason


# -- numbers without JSON ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "expected", "note"),
    [
        ("Tile 1: 0.3, Tile 2: 0.8", [0.3, 0.8], "k: v pairs in text (1-based)"),
        ("**Tile 2**: 8\n**Tile 1**: 3", [0.3, 0.8], "k: v pairs in text (1-based)"),
        ("sector_0 = 0.3; sector_1 = 0.8; sector_2 = 0.1", [0.3, 0.8], "kept indices 0..1, dropped 1"),
        ("0.3 0.8", [0.3, 0.8], "numbers from text"),
        ("Scores: 30%, 80%.", [0.3, 0.8], "percent strings"),
        ('{"scores": [0.3, 0.8', [0.3, 0.8], "numbers from text"),  # truncated reply
    ],
)
def test_numbers_are_salvaged_from_text(text: str, expected: list[float], note: str) -> None:
    result = parse_scores(text, 2)
    assert result.ok, result.reason
    np.testing.assert_allclose(result.value, expected, rtol=0, atol=1e-12)
    assert note in result.notes
    assert "numbers as strings" not in result.notes


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("0.3 0.8 0.1", "expected 2 numbers in text, found 3"),
        ("Tile 1: 0.3", "expected 2 scores, got 1"),
        ("Tile 1: 0.3, Tile 3: 0.8", "missing index 2"),
        ("Both tiles look the same to me.", "no JSON or numbers found"),
        # decodable JSON of the wrong shape is not mined for its numbers
        ('[{"t": 1, "s": 0.3}, {"t": 2, "s": 0.8}]', "object 1 has no score field"),
    ],
)
def test_text_salvage_rejections(text: str, reason: str) -> None:
    assert rejected(text, 2) == reason


# -- empty, refusals, non-strings --------------------------------------------------------------


@pytest.mark.parametrize("text", ["", "   \n\t ", "\ufeff", "<think>[0.5, 0.5]</think>"])
def test_empty_replies(text: str) -> None:
    assert rejected(text, 2) == "empty reply"
    assert parse_phrases(text).reason == "empty reply"
    assert parse_score_lists(text, PYRAMID).reason == "empty reply"


@pytest.mark.parametrize(
    "text",
    [
        "I'm sorry, but I can't help with that.",
        "I\u2019m sorry, I cannot assess these 2 images.",  # typographic apostrophe
        "As an AI language model, I can't rate tile 1 or tile 2.",
        "I cannot determine traversability from 2 sectors: 0.5",
        "I am unable to see the images. [placeholder]",
    ],
)
def test_refusals_are_not_mined_for_numbers(text: str) -> None:
    assert rejected(text, 2) == "refusal"
    assert parse_phrases(text).reason == "refusal"
    assert parse_score_lists(text, {"coarse": 1}).reason == "refusal"


def test_a_hedged_reply_with_valid_json_is_accepted() -> None:
    np.testing.assert_array_equal(accepted("I can't be certain, but: [0.2, 0.8]", 2), [0.2, 0.8])


@pytest.mark.parametrize(("text", "name"), [(None, "NoneType"), (3, "int"), ([0.1, 0.2], "list")])
def test_non_strings_are_rejected(text: object, name: str) -> None:
    assert rejected(text, 2) == f"reply is not a string ({name})"
    assert parse_phrases(text).reason == f"reply is not a string ({name})"
    assert parse_score_lists(text, PYRAMID).reason == f"reply is not a string ({name})"


def test_bytes_are_decoded() -> None:
    result = parse_scores(b"[0.2, 0.8]", 2)
    np.testing.assert_array_equal(result.value, [0.2, 0.8])
    assert "decoded bytes" in result.notes
    assert not parse_scores(b"\xff\xfe[0.2, \x80]", 2).ok


@pytest.mark.parametrize("n", [0, -1, 2.0, True, "3", None])
def test_bad_n_expected_is_a_programming_error(n: object) -> None:
    with pytest.raises(ValueError, match="n_expected must be a positive int"):
        parse_scores("[0.5]", n)  # type: ignore[arg-type]


def test_numpy_int_n_expected_is_accepted() -> None:
    assert accepted("[0.5, 0.5]", np.int64(2)).shape == (2,)


# -- parse_score_lists -------------------------------------------------------------------------


def pyramid_reply(scale: float = 1.0) -> tuple[dict[str, list[float]], str]:
    rng = np.random.default_rng(7)
    lists = {name: list(np.round(rng.uniform(0, 1, n), 3)) for name, n in PYRAMID.items()}
    return lists, json.dumps({name: [v * scale for v in values] for name, values in lists.items()})


@pytest.mark.parametrize("scale", [1.0, 10.0, 100.0])
def test_score_lists_round_trip(scale: float) -> None:
    lists, text = pyramid_reply(scale)
    result = parse_score_lists(f"Here you go:\n```json\n{text}\n```", PYRAMID)
    assert result.ok, result.reason
    assert list(result.value) == list(PYRAMID)
    for name, values in lists.items():
        np.testing.assert_allclose(result.value[name], values, rtol=0, atol=1e-9)


def test_score_lists_keys_are_case_insensitive_and_nested_objects_are_searched() -> None:
    text = '{"result": {"Coarse": [0.1], "MID ": [0.2, 0.3], "fine-grid": [0.4]}}'
    result = parse_score_lists(text, {"coarse": 1, "mid": 2, "fine_grid": 1})
    assert result.ok, result.reason
    np.testing.assert_array_equal(result.value["mid"], [0.2, 0.3])


def test_score_lists_share_one_scale() -> None:
    # On 0-10 overall: the coarse list's max (0.8) alone would read as 0-1.
    result = parse_score_lists('{"coarse": [0.5, 0.8], "mid": [2, 9, 4]}', {"coarse": 2, "mid": 3})
    np.testing.assert_allclose(result.value["coarse"], [0.05, 0.08], rtol=0, atol=1e-12)
    np.testing.assert_allclose(result.value["mid"], [0.2, 0.9, 0.4], rtol=0, atol=1e-12)
    assert result.notes == ("scale 0-10 -> 0-1",)


def test_score_lists_each_list_may_use_any_container() -> None:
    text = '{"coarse": {"1": 0.1, "2": 0.2}, "mid": [{"cell": 1, "score": "0.3"}]}'
    result = parse_score_lists(text, {"coarse": 2, "mid": 1})
    assert result.ok, result.reason
    assert "coarse: index keys (1-based)" in result.notes
    assert "mid: numbers as strings" in result.notes


def test_score_lists_in_prose_without_an_object() -> None:
    result = parse_score_lists("coarse: [1, 2]\nmid = [3, 4, 5]", {"coarse": 2, "mid": 3})
    assert result.ok, result.reason
    np.testing.assert_allclose(result.value["mid"], [0.3, 0.4, 0.5], rtol=0, atol=1e-12)
    assert "lists found in prose" in result.notes


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ('{"coarse": [0.1, 0.2], "mid": [0.3]}', "missing key 'fine'"),
        ('{"coarse": [0.1, 0.2], "mid": [0.3, 0.4], "fine": [0.1]}', "'mid': expected 1 scores, got 2"),
        ('{"coarse": [0.1, 0.2], "mid": [NaN], "fine": [0.1]}', "'mid': score 1 is NaN"),
        ('{"coarse": [0.1, -1], "mid": [0.3], "fine": [0.1]}', "'coarse': score 2 is negative"),
        ('{"coarse": [1, 2], "mid": [300], "fine": [1]}', "scores exceed 100: cannot infer scale"),
        ('{"scores": [0.1, 0.2, 0.3, 0.4]}', "no JSON object with keys coarse, mid, fine"),
        ("[0.1, 0.2, 0.3, 0.4]", "no JSON object with keys coarse, mid, fine"),
    ],
)
def test_score_lists_rejections_name_the_key(text: str, reason: str) -> None:
    result = parse_score_lists(text, {"coarse": 2, "mid": 1, "fine": 1})
    assert not result.ok
    assert result.reason == reason


def test_score_lists_prefer_the_object_with_the_most_keys_for_the_reason() -> None:
    text = 'Example {"coarse": [0]} then {"coarse": [0.1, 0.2], "mid": [NaN]}'
    assert parse_score_lists(text, {"coarse": 2, "mid": 1}).reason == "'mid': score 1 is NaN"


@pytest.mark.parametrize(
    ("sizes", "match"),
    [
        ({}, "non-empty mapping"),
        ([("coarse", 6)], "non-empty mapping"),
        ({"coarse": 0}, r"sizes\['coarse'\] must be a positive int"),
        ({"coarse": 1.5}, r"sizes\['coarse'\] must be a positive int"),
        ({"": 3}, "keys must be non-empty str"),
        ({3: 3}, "keys must be non-empty str"),
        ({"Fine": 2, "fine": 3}, "must differ after case folding"),
    ],
)
def test_bad_sizes_are_a_programming_error(sizes: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        parse_score_lists("{}", sizes)  # type: ignore[arg-type]


# -- parse_phrases -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text",
    [
        '{"goal": "red library entrance", "exploration": "path through the woods"}',
        '{"goal_phrase": "red library entrance", "exploration_phrase": "path through the woods"}',
        '{"x_g": "red library entrance", "x_e": "path through the woods"}',
        '{"Target": "red library entrance", "Route": "path through the woods"}',
        '{"target": " red library\\n entrance ", "path": "path through the woods"}',
        "{'goal': 'red library entrance', 'exploration': 'path through the woods',}",
        'Here:\n```json\n{"result": {"goal": "red library entrance", '
        '"exploration": "path through the woods"}}\n```',
        '{"goal": ["red library entrance"], "exploration": ["path", "through the woods"]}',
        "Goal: red library entrance\nExploration: path through the woods",
        '- **Goal phrase (x_g):** "red library entrance"\n- **Route:** path through the woods',
        '{goal: "red library entrance", path: "path through the woods"}',
        "Goal: red library entrance, Exploration: path through the woods",
    ],
)
def test_phrases_key_variants(text: str) -> None:
    result = parse_phrases(text)
    assert result.ok, result.reason
    assert result.value.goal == "red library entrance"
    assert result.value.exploration.replace(",", "") == "path through the woods"


@pytest.mark.parametrize(
    "text",
    [
        '{"goal": "red door"}',
        '{"goal": "red door", "exploration": ""}',
        '{"goal": "red door", "exploration": null}',
        '{"goal": "red door", "exploration": 3}',
        "Goal: red door",
    ],
)
def test_missing_exploration_falls_back_to_the_goal(text: str) -> None:
    result = parse_phrases(text)
    assert result.value == Phrases(goal="red door", exploration="red door")
    assert any(note.endswith("using the goal phrase") for note in result.notes)


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ('{"goal": "", "exploration": "lawn"}', "goal is empty"),
        ('{"goal": "   ", "exploration": "lawn"}', "goal is empty"),
        ('{"goal": null, "exploration": "lawn"}', "goal is missing or null"),
        ('{"goal": 7, "exploration": "lawn"}', "goal is not a string (int)"),
        ('{"exploration": "lawn"}', "no goal phrase found"),
        ("red library entrance", "no goal phrase found"),
    ],
)
def test_phrases_rejections(text: str, reason: str) -> None:
    assert parse_phrases(text).reason == reason


# -- properties --------------------------------------------------------------------------------

json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers()
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12)
    | st.sampled_from(["0.5", "70%", "nan", "tile 1", "red door"]),
    lambda children: (
        st.lists(children, max_size=8)
        | st.dictionaries(
            st.sampled_from(
                ["scores", "goal", "exploration", "tile", "score", "coarse", "mid", "0", "1", "2"]
            )
            | st.text(max_size=6),
            children,
            max_size=6,
        )
    ),
    max_leaves=30,
)
wrappers = st.sampled_from(
    ["{}", "Sure! Here you go: {} Hope this helps.", "```json\n{}\n```", "```\n{}\n```"]
)
replies = st.one_of(
    st.text(),
    st.binary().map(lambda raw: raw.decode("utf-8", errors="replace")),
    st.binary(),
    st.builds(lambda value, wrapper: wrapper.format(json.dumps(value)), json_values, wrappers),
    st.builds(lambda value, wrapper: wrapper.format(repr(value)), json_values, wrappers),  # Python literals
    st.text(alphabet="[]{}\"',:0123456789.-eE% \ntruefalsnul", max_size=60),
)


def assert_no_internal_error(result: ParseResult[object]) -> None:
    assert result.ok == (result.reason is None)
    assert result.reason is None or not result.reason.startswith("internal parser error"), result.reason


@FAST
@given(replies, st.integers(1, 8))
def test_parse_scores_never_raises(text: object, n: int) -> None:
    result = parse_scores(text, n)
    assert_no_internal_error(result)
    if result.ok:
        assert result.value.dtype == np.float64
        assert result.value.shape == (n,)
        assert np.all(np.isfinite(result.value))
        assert np.all((result.value >= 0.0) & (result.value <= 1.0))


@FAST
@given(
    replies,
    st.dictionaries(st.sampled_from(["coarse", "mid", "fine", "scores"]), st.integers(1, 4), min_size=1),
)
def test_parse_score_lists_never_raises(text: object, sizes: dict[str, int]) -> None:
    result = parse_score_lists(text, sizes)
    assert_no_internal_error(result)
    if result.ok:
        assert list(result.value) == list(sizes)
        for name, n in sizes.items():
            values = result.value[name]
            assert values.dtype == np.float64 and values.shape == (n,)
            assert np.all(np.isfinite(values)) and np.all((values >= 0.0) & (values <= 1.0))


@FAST
@given(replies)
def test_parse_phrases_never_raises(text: object) -> None:
    result = parse_phrases(text)
    assert_no_internal_error(result)
    if result.ok:
        assert isinstance(result.value, Phrases)
        assert isinstance(result.value.goal, str) and result.value.goal.strip()
        assert isinstance(result.value.exploration, str)


@FAST
@given(
    st.lists(st.floats(0.0, 1.0), min_size=1, max_size=16),
    st.sampled_from([1.0, 10.0, 100.0]),
    st.sampled_from(
        ["{}", '{{"scores": {}}}', "Sure! Here are the scores: {} Hope this helps.", "```json\n{}\n```"]
    ),
)
def test_scores_round_trip(values: list[float], scale: float, wrapper: str) -> None:
    raw = [value * scale for value in values]
    result = parse_scores(wrapper.format(json.dumps(raw)), len(values))
    assert result.ok, result.reason
    np.testing.assert_allclose(result.value, scale_rule(raw), rtol=0, atol=1e-9)
    if max(raw) > scale / 10.0 or scale == 1.0:  # the scale is recoverable: the original comes back
        np.testing.assert_allclose(result.value, values, rtol=0, atol=1e-9)


@FAST
@given(
    st.lists(st.floats(0.0, 1.0), min_size=1, max_size=16), st.randoms(use_true_random=False), st.booleans()
)
def test_indexed_round_trip_restores_order(values: list[float], random, zero_based: bool) -> None:
    base = 0 if zero_based else 1
    objects = [{"tile": base + k, "score": value} for k, value in enumerate(values)]
    random.shuffle(objects)
    result = parse_scores(json.dumps(objects), len(values))
    assert result.ok, result.reason
    np.testing.assert_array_equal(result.value, values)


@FAST
@given(st.text(min_size=1).filter(lambda s: s.strip()), st.text())
def test_phrases_round_trip(goal: str, exploration: str) -> None:
    result = parse_phrases(json.dumps({"goal": goal, "exploration": exploration}))
    assert result.ok, result.reason
    assert result.value.goal == " ".join(goal.split())
    expected = " ".join(exploration.split()) or result.value.goal
    assert result.value.exploration == expected


def test_round_trip_is_exact_on_0_1() -> None:
    values = [math.nextafter(0.0, 1.0), 0.1, 1.0 / 3.0, math.nextafter(1.0, 0.0), 1.0]
    np.testing.assert_array_equal(accepted(json.dumps(values), 5), values)
