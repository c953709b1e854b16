"""Small surprises of the third attack round: registry names that read as flags, a render killed mid-write."""

from __future__ import annotations

import os
import signal

import pytest

from sb3_wildfire.cli import main
from sb3_wildfire.common.files import is_temporary
from sb3_wildfire.common.validation import check_registry_name
from sb3_wildfire.envs.scenarios import register_scenario


@pytest.mark.parametrize("name", ["-h", "--", "-calm", "café", "Calm", "", "a" * 65, "a_b", "a b"])
def test_a_registry_name_is_ascii_lower_case_letters_digits_and_dashes_not_leading(name):
    with pytest.raises(ValueError, match=r"`name` must be ASCII lower-case letters, digits and '-', starting with"):
        check_registry_name(name)
    with pytest.raises(ValueError, match="`name` must be ASCII"):
        register_scenario(name, {"wind_speed": 1.0})


@pytest.mark.parametrize("name", ["dqn", "ppo-lstm", "dry-windy-hills", "2x", "a" * 64])
def test_good_registry_names_pass(name):
    assert check_registry_name(name) == name


def _temporaries(folder):
    return sorted(entry.name for entry in folder.iterdir() if is_temporary(entry.name))


def test_a_render_removes_what_a_killed_render_of_its_file_left(tmp_path, capsys):
    left = tmp_path / ".fire.k1ll3d.tmp.gif"  # what `kill -9` in the middle of a render leaves
    left.write_bytes(b"")
    other = tmp_path / ".other.k1ll3d.tmp.gif"  # another file's: not this render's to remove
    other.write_bytes(b"")
    output = tmp_path / "fire.gif"
    assert main(["render", "--pretrained", "--output", str(output), "--grid-size", "8", "--max-cycles", "3"]) == 0
    assert output.stat().st_size > 0
    assert _temporaries(tmp_path) == [other.name]


def test_sigterm_in_a_render_leaves_no_temporary_and_one_line(tmp_path, monkeypatch, capsys):
    from sb3_wildfire import episodes

    original = episodes.play_episode

    def play_then_terminate(*args, **kwargs):
        for index, item in enumerate(original(*args, **kwargs)):
            if index == 2:
                os.kill(os.getpid(), signal.SIGTERM)  # raised as Terminated right here, in the main thread
            yield item

    monkeypatch.setattr(episodes, "play_episode", play_then_terminate)
    before = signal.getsignal(signal.SIGTERM)
    output = tmp_path / "fire.gif"
    status = main(["render", "--pretrained", "--output", str(output), "--grid-size", "8", "--max-cycles", "20"])
    assert status == 128 + signal.SIGTERM
    assert capsys.readouterr().err == "sb3-wildfire render: interrupted by SIGTERM\n"
    assert not output.exists() and _temporaries(tmp_path) == []
    assert signal.getsignal(signal.SIGTERM) is before  # the command's handler is gone with the command
