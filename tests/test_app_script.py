"""Input-script parsing: valid timelines load sorted; every invalid field is named in the error."""
import json

import pytest

from clothlab.app.errors import UserError
from clothlab.app.sandbox.script import load_script, parse_script


def test_valid_script_parses_sorted_with_pixels_and_settings():
    s = parse_script({"events": [
        {"t": 1.5, "release": {}},
        {"t": 0.5, "grab": {"pixel": [10, 20], "side": True}},
        {"t": 0.6, "move": {"pixel": [30.5, 40]}},
        {"t": 2.0, "wind": {"strength": 5, "direction": [1, 0, 0]}},
        {"t": 3.0, "set": {"shadows": False, "pcf": 9, "solver": "jacobi", "bend_distance": 4}},
    ]}, "a.json", 64, 48)
    assert [e.kind for e in s.events] == ["grab", "move", "release", "wind", "set"]
    assert s.events[0].args == {"pixel": (10.0, 20.0), "side": True}
    assert s.events[3].args == {"strength": 5.0, "direction": (1.0, 0.0, 0.0)}
    assert s.events[4].args["pcf"] == 9 and s.events[4].args["shadows"] is False
    # fires before the first step starting at or after t: ceil(t * rate)
    assert s.step_index(s.events[0], 100) == 50 and s.step_index(s.events[1], 60) == 36


@pytest.mark.parametrize("events, needle", [
    ([{"t": 0, "grab": {"pixel": [64, 5]}}], "events[0].grab.pixel must be [x, y] inside 0..63, 0..47"),
    ([{"t": 0, "grab": {"pixel": [1]}}], "events[0].grab.pixel must be [x, y]"),
    ([{"t": 0, "grab": {}}], "events[0].grab.pixel is required"),
    ([{"t": 0, "grab": {"pixel": [1, 1], "side": 1}}], "events[0].grab.side must be true or false"),
    ([{"t": -1, "release": {}}], "events[0].t must be a number >= 0"),
    ([{"release": {}}], "events[0].t is required"),
    ([{"t": 0, "jump": {}}], "events[0]: unknown action 'jump'"),
    ([{"t": 0, "release": {}, "grab": {"pixel": [1, 1]}}], "events[0]: needs exactly one action"),
    ([{"t": 0, "release": {}}, {"t": 1, "wind": {"strength": "x"}}], "events[1].wind.strength must be a number"),
    ([{"t": 0, "wind": {"direction": [0, 0, 0]}}], "events[0].wind.direction must not be the zero vector"),
    ([{"t": 0, "set": {"shadow": True}}], "events[0].set: unknown setting 'shadow'"),
    ([{"t": 0, "set": {"pcf": 4}}], "events[0].set.pcf must be one of 1, 9, 16"),
    ([{"t": 0, "set": {"iterations": 0}}], "events[0].set.iterations must be in 1..64"),
    ([{"t": 0, "move": {"pixel": [1, 1]}}], "events[0].move: no grab is held"),
    ([{"t": 0, "grab": {"pixel": [1, 1]}}, {"t": 1, "grab": {"pixel": [1, 1]}}], "events[1].grab: a grab is already held"),
    ([{"t": 0, "release": {"now": 1}}], "events[0].release: unknown field 'now'"),
])
def test_invalid_scripts_name_the_field(events, needle):
    with pytest.raises(UserError) as e:
        parse_script({"events": events}, "in.json", 64, 48)
    msg = str(e.value)
    assert msg.startswith("script in.json: ") and needle in msg, msg


def test_file_level_errors(tmp_path):
    with pytest.raises(UserError, match="no such file"):
        load_script(tmp_path / "none.json")
    p = tmp_path / "bad.json"
    p.write_text("{not json")
    with pytest.raises(UserError, match="bad.json: not valid JSON"):
        load_script(p)
    p.write_text(json.dumps({"evnts": []}))
    with pytest.raises(UserError, match="\"events\" list"):
        load_script(p)
