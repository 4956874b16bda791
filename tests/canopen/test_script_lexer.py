"""Issue 15, defects 1 and 2: lines end at a newline only (a comment cannot hide a command),
and compile never raises on any input, in bounded time (bounded input, capped errors and
suggestions).  The fuzz tests use fixed seeds and a fixed number of cases."""
from __future__ import annotations

import random

import pytest

from canopen import script as cs
from canopen.script import CommandParser, ScriptError, compile_line, compile_script, split_lines
from co_helpers import GOOD_CIA402, mutate

GOOD = ["Open virtual:robot", "Init 500k", "StartRemoteNode 0", "WaitBootup 1 2000",
        "WaitState 1 operational", "Sync", "SdoWrite 1 0x6060 0 i8 3", "SdoWrite 2 0x607A 0 i32 -1000",
        "SdoRead 1 0x6041 0 u16", "SdoRead 1 0x6064 0 i32 expect 0", "SdoWrite 1 0x6099 1 f32 1.5e3",
        "PdoWrite 1 1 0x0F 0x00", "Send 0x080", "Sleep 10", "LssSwitchGlobal configuration",
        "LssSetNodeId 5", "LssSetBitTiming 2", "LssStore", "ResetNode 0", "Close",
        "# comment", "// comment", "", "   "] + GOOD_CIA402

# every character that str.splitlines() takes for a line end besides \n and \r\n
HIDDEN_BREAKS = ["\x0b", "\x0c", "\x1c", "\x1d", "\x1e", "\x85", "\u2028", "\u2029", "\r"]


@pytest.mark.parametrize("brk", HIDDEN_BREAKS)
def test_a_comment_cannot_hide_a_command(brk):
    text = f"Open virtual:robot\nSdoWrite 1 0x6060 0 i8 3 // x{brk}SdoWrite 1 0x6060 0 i8 1\nSync\nClose\n"
    commands, errors = compile_script(text)
    assert [line for line, _ in errors] == [2]
    assert f"U+{ord(brk):04X}" in errors[0][1] and "column 30" in errors[0][1]
    # the line with the hidden command is not compiled at all, and later lines keep their numbers
    assert [(c.line, c.name) for c in commands] == [(1, "Open"), (3, "Sync"), (4, "Close")]
    assert all(c.args != (1, 0x6060, 0, "i8", 1) for c in commands)


def test_the_parser_refuses_to_run_a_script_with_a_hidden_break():
    p = CommandParser(None)
    p.set_source("Sync // note\x0bSdoWrite 1 0x6060 0 i8 1\n")
    assert p.compile() and p.commands == []
    with pytest.raises(ScriptError) as e:
        p.execute()
    assert e.value.line == 1


@pytest.mark.parametrize("ch", ["\x00", "\x07", "\x1b", "\x7f", "\x9b", "\u202e", "\u2066", "\ufeff"])
def test_other_control_and_bidi_characters_are_errors_naming_the_line(ch):
    commands, errors = compile_script(f"Sync\nSync\n# looks harmless {ch} here\n")
    assert len(commands) == 2 and len(errors) == 1 and errors[0][0] == 3
    assert f"U+{ord(ch):04X}" in errors[0][1]


def test_crlf_and_tabs_are_fine_and_line_numbers_match_newlines():
    text = "Sync\r\n\tSleep\t5 // tab\r\n\r\nSdoRead 1 0x6041 0 u16\r\n"
    commands, errors = compile_script(text)
    assert errors == []
    assert [(c.line, c.name) for c in commands] == [(1, "Sync"), (2, "Sleep"), (4, "SdoRead")]
    assert [n for n, _, _ in split_lines(text)] == [1, 2, 3, 4]


def test_check_counts_commands_by_newlines(tmp_path, capsys):
    from core.cli import main

    f = tmp_path / "four.cos"
    f.write_text("Open virtual:robot\nSdoWrite 1 0x6060 0 i8 3 // x\x0bSdoWrite 1 0x6060 0 i8 1\nSync\nClose\n",
                 newline="")
    assert main(["script", "check", str(f)]) == 2
    err = capsys.readouterr().err
    assert f"{f}:2: control character U+000B (vertical tab)" in err
    assert "ok (" not in err


def test_compile_line_refuses_more_than_one_line():
    with pytest.raises(ScriptError, match="newline"):
        compile_line("Sync\nSync")
    with pytest.raises(ScriptError, match="U\\+000C"):
        compile_line("Sync\x0cSync")


# ----------------------------------------------------------------------------- defect 2: never raise
@pytest.mark.parametrize("value", ["1" + "0" * 400, "-1" + "0" * 400, "0x" + "F" * 300, "1" * 5000,
                                   "1e400", "0b" + "1" * 2000, "9" * 81, "1." + "0" * 5000])
@pytest.mark.parametrize("tname", ["f32", "i32", "u8"])
def test_huge_numbers_are_errors_not_exceptions(value, tname):
    commands, errors = compile_script(f"SdoWrite 1 0x6060 0 {tname} {value}\n"
                                      f"SdoRead 1 0x6060 0 {tname} expect {value}\nSleep {value}\n")
    assert commands == [] and [line for line, _ in errors] == [1, 2, 3]
    for _, msg in errors:
        assert "set_int_max_str_digits" not in msg and len(msg) < 300


def test_long_words_are_cut_in_messages():
    _, errors = compile_script("X" * 4000 + "\nSdoWrite 1 0x6060 0 " + "q" * 3000 + " 1\n")
    assert len(errors) == 2 and all(len(m) < 300 for _, m in errors)
    assert "(4000 characters)" in errors[0][1]


def test_too_long_a_line_is_an_error():
    _, errors = compile_script("Sync\nSync // " + "x" * cs.MAX_LINE_CHARS + "\n")
    assert errors == [(2, f"the line has {cs.MAX_LINE_CHARS + 8} characters; the limit is {cs.MAX_LINE_CHARS}")]


def test_errors_are_capped_and_suggestions_too():
    n = cs.MAX_ERRORS * 50
    commands, errors = compile_script("Snyc\n" * n)
    assert commands == [] and len(errors) == cs.MAX_ERRORS + 1
    assert errors[-1] == (cs.MAX_ERRORS, f"too many errors: compilation stopped after {cs.MAX_ERRORS}")
    hinted = [m for _, m in errors if "did you mean Sync?" in m]
    assert len(hinted) == cs.MAX_SUGGESTIONS


def test_too_big_a_script_is_one_error_and_never_split():
    text = "Sync\n" * (cs.MAX_SCRIPT_CHARS // 5 + 1)
    commands, errors = compile_script(text)
    assert commands == [] and len(errors) == 1 and "the limit is" in errors[0][1]
    p = CommandParser(None)
    p.set_source(text)
    assert p.lines == [] and len(p.compile()) == 1


def test_cli_refuses_a_file_larger_than_the_limit_without_reading_it_all(tmp_path, capsys):
    from core.cli import main

    f = tmp_path / "huge.cos"
    with open(f, "wb") as out:
        out.truncate(4 * cs.MAX_SCRIPT_CHARS + 10)       # sparse: no disk used
    assert main(["script", "check", str(f)]) == 2
    assert "larger than" in capsys.readouterr().err


# ----------------------------------------------------------------------------- fuzz
_ALPHABET = ("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789 \t#/:+-.xXbB_eE"
             "\x00\x0b\x0c\r\x1c\x85\u2028\u202e\ufeff\xe9\u0663\U0001F600")
_TOKENS = ["0", "-1", "0x", "0x6040", "255", "256", "1e999", "nan", "inf", "-inf", "expect", "u8", "i32",
           "f32", "u64", "operational", "waiting", "virtual:", ":", "//", "#", "9" * 90, "1" + "0" * 400,
           "0b", "+", "1.5", ".5e-3", "1M", "800k", "0.5M"]


def _random_line(rng: random.Random) -> str:
    r = rng.random()
    if r < 0.3:
        return "".join(rng.choice(_ALPHABET) for _ in range(rng.randrange(0, 60)))
    words = [rng.choice(list(cs.COMMANDS)) if rng.random() < 0.8 else rng.choice(_TOKENS)]
    words += [rng.choice(_TOKENS) for _ in range(rng.randrange(0, 8))]
    return " ".join(words)


def _mutate(rng: random.Random, text: str) -> str:
    return "".join(mutate(rng, text, _ALPHABET, rng.randrange(1, 40)))


def _check(text: str) -> None:
    commands, errors = compile_script(text)          # must not raise
    assert len(errors) <= cs.MAX_ERRORS + 1
    lines = text.split("\n")
    n_lines = len(lines)
    for line, msg in errors:
        assert 1 <= line <= n_lines and isinstance(msg, str) and len(msg) < 400
        assert "cannot compile this line" not in msg, msg     # no check crashed inside
    for c in commands:
        assert c.name in cs.COMMANDS and 1 <= c.line <= n_lines
        assert not cs._FORBIDDEN_RE.search(c.text)
        # a compiled command is the text of its own line, and that line alone
        assert c.text in lines[c.line - 1]


@pytest.mark.parametrize("seed", range(40))
def test_fuzz_random_scripts_never_raise(seed):
    rng = random.Random(seed)
    _check("\n".join(_random_line(rng) for _ in range(rng.randrange(1, 300))))


@pytest.mark.parametrize("seed", range(40))
def test_fuzz_mutated_good_scripts_never_raise(seed):
    rng = random.Random(1000 + seed)
    good = "\n".join(rng.choice(GOOD) for _ in range(200))
    assert compile_script(good)[1] == []
    _check(_mutate(rng, good))


@pytest.mark.parametrize("seed", range(3))
def test_fuzz_megabyte_scripts_never_raise(seed):
    rng = random.Random(5000 + seed)
    # about 2 MB: mostly good lines (every one is compiled), some mutated
    lines = [rng.choice(GOOD) for _ in range(80_000)]
    for _ in range(150):
        i = rng.randrange(len(lines))
        lines[i] = _mutate(rng, lines[i])
    text = "\n".join(lines)
    assert len(text) > 1_000_000
    _check(text)
    # and the same size of pure noise: stops at MAX_ERRORS
    noise = "".join(rng.choice(_ALPHABET) for _ in range(2_000_000))
    _check(noise)
