"""Device spec parsing."""

from __future__ import annotations

import pytest

from prehension.glove_daemon import SpecError
from prehension.glove_daemon.drivers import open_driver
from prehension.glove_daemon.spec import parse_spec


def test_parse_serial_spec_with_options():
    spec = parse_spec("5dt16:/dev/ttyUSB0?baud=19200")
    assert (spec.scheme, spec.path, spec.options) == ("5dt16", "/dev/ttyUSB0", {"baud": "19200"})
    assert spec.number("baud", 1) == 19200.0


def test_parse_sim_and_replay():
    assert parse_spec("sim:").path == ""
    assert parse_spec("sim:?rate=120&period=2").options == {"rate": "120", "period": "2"}
    spec = parse_spec("replay:/tmp/a b.hand?speed=2")
    assert spec.path == "/tmp/a b.hand" and spec.options == {"speed": "2"}


@pytest.mark.parametrize("text, fragment", [
    ("/dev/ttyUSB0", "no scheme"),
    ("glove9000:/dev/x", "unknown device scheme"),
    ("5dt16:/dev/x?speed=3", "unknown option"),
    ("5dt16:?baud=19200", "needs a serial port"),
    ("replay:", "needs a file"),
    ("sim:?rate", "key=value"),
])
def test_bad_specs_name_the_problem(text, fragment):
    with pytest.raises(SpecError, match=fragment):
        parse_spec(text)


@pytest.mark.parametrize("text, fragment", [
    ("sim:?rate=fast", "not a number"),
    ("sim:?rate=0", "outside"),
    ("sim:?rate=inf", "finite"),
    ("cyberglove:/dev/x?sensors=20", "18 or 22"),
    ("5dt5:/dev/x?mode=burst", "must be one of"),
    ("text:/dev/x?range=10:5", "LO < HI"),
])
def test_bad_option_values(text, fragment):
    with pytest.raises(SpecError, match=fragment):
        open_driver(parse_spec(text))


def test_roles():
    with pytest.raises(SpecError, match="--tracker"):
        open_driver(parse_spec("fastrak:/dev/x"), "glove")
    with pytest.raises(SpecError, match="no palm values"):
        open_driver(parse_spec("text:/dev/x"), "tracker")
    assert open_driver(parse_spec("text:/dev/x?values=16"), "tracker").profile.palm
    with pytest.raises(SpecError):
        open_driver(parse_spec("5dt16:/dev/x"), "tracker")
