"""Modifier grammar (oiiotool's extract_options) and typed getters."""

from __future__ import annotations

import pytest

from oiio_plugins._options import (
    CommandError,
    Options,
    extract_options,
    parse_option_defaults,
)
from oiio_plugins.cli import main


@pytest.mark.parametrize(
    "token, name, expected",
    [
        ("--reshadow", "--reshadow", {}),
        ("--reshadow:", "--reshadow", {}),
        (
            "--reshadow:bias=0.01:engine='embree'",
            "--reshadow",
            {"bias": "0.01", "engine": "embree"},
        ),
        ('-o:name="a:b":half=1', "-o", {"name": "a:b", "half": "1"}),
        ("-o:name='x=1:y=2'", "-o", {"name": "x=1:y=2"}),
        ("--x:color=1,0,0", "--x", {"color": "1,0,0"}),
        # not name=value: skipped, as oiiotool does
        ("--x:junk:a=1", "--x", {"a": "1"}),
        ("--x:a=:b=2", "--x", {"b": "2"}),
        ("--x:=3:b=2", "--x", {"b": "2"}),
        # unclosed quote: no value; parsing goes on at the next colon
        ("--x:a='open:b=2", "--x", {"b": "2"}),
        # a backslash escapes the quote inside a quoted value
        (r"--x:s='it\'s':t=1", "--x", {"s": "it's", "t": "1"}),
        # the last of a repeated name wins
        ("--x:a=1:a=2", "--x", {"a": "2"}),
        ("--x:path=/tmp/a.exr", "--x", {"path": "/tmp/a.exr"}),
    ],
)
def test_extract_options(token, name, expected):
    assert extract_options(token) == (name, expected)


def test_parse_option_defaults():
    text = "Composite (options: filter=auto, epsilon=, zeroisinf=0, n=2) more text"
    assert parse_option_defaults(text) == {
        "filter": "auto",
        "epsilon": "",
        "zeroisinf": "0",
        "n": "2",
    }
    assert parse_option_defaults("No options here") == {}


def test_typed_getters():
    opts = Options({"f": "0.5", "i": "3", "s": "box", "b": "yes", "z": "0"})
    assert opts.get_float("f") == 0.5
    assert opts.get_int("i") == 3
    assert opts.get_str("s") == "box"
    assert opts.get_bool("b") is True
    assert opts.get_bool("z", True) is False
    # defaults when absent
    assert opts.get_float("missing", 1.5) == 1.5
    assert opts.get_int("missing", 7) == 7
    assert opts.get_str("missing", "d") == "d"
    assert opts.get_bool("missing", True) is True


@pytest.mark.parametrize(
    "getter, value, kind",
    [
        ("get_float", "abc", "float"),
        ("get_int", "1.5", "int"),
        ("get_int", "x", "int"),
        ("get_bool", "maybe", "0 or 1"),
    ],
)
def test_bad_value_is_an_error(getter, value, kind):
    opts = Options({"bias": value})
    with pytest.raises(CommandError) as info:
        getattr(opts, getter)("bias")
    assert str(info.value) == (
        f"Invalid value {value!r} for modifier 'bias' (expected {kind})"
    )


def test_unknown_names():
    opts = Options({"bias": "1", "biass": "2"}, known=["bias", "engine"])
    assert opts.unknown() == ["biass"]
    assert Options({"x": "1"}).unknown() == []  # known=None: all known


def test_bad_modifier_value_from_cli(pair, tmp_path, capsys):
    a, b = pair
    out = tmp_path / "c.exr"
    rc = main([a, b, "--zcomposite:epsilon=abc", "-o", str(out)])
    err = capsys.readouterr().err
    assert rc == 1
    assert err.startswith(
        "reshadow ERROR: -zcomposite : Invalid value 'abc' for modifier 'epsilon' "
        "(expected float)"
    )
    assert not out.exists()


def test_unknown_modifier_warns_and_runs(pair, tmp_path, capsys):
    a, b = pair
    out = tmp_path / "c.exr"
    rc = main([a, b, "--zcomposite:biass=1", "-o", str(out)])
    err = capsys.readouterr().err
    assert rc == 0
    assert err.startswith("reshadow WARNING: -zcomposite : unknown modifier 'biass'")
    assert out.exists()


def test_quoted_modifier_reaches_the_command(pair, tmp_path, capsys):
    a, _ = pair
    out = tmp_path / "c.exr"
    rc = main([a, "--attrib:type='string'", "note", "a:b", "-o", str(out)])
    assert rc == 0, capsys.readouterr().err
    import OpenImageIO as oiio

    assert oiio.ImageBuf(str(out)).spec().getattribute("note") == "a:b"
