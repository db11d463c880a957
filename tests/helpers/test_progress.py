"""The progress bar draws on terminals only, and leaves no trace when done."""

from __future__ import annotations

import io

import pytest

from optdesign._progress import Progress, progress, progress_enabled


class FakeTTY(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_silent_when_not_a_terminal() -> None:
    s = io.StringIO()
    assert not progress_enabled(s)
    assert list(progress(range(5), desc="x", stream=s)) == [0, 1, 2, 3, 4]
    assert s.getvalue() == ""


def test_draws_on_a_terminal_and_erases_itself(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("OPTDESIGN_NO_PROGRESS", raising=False)
    s = FakeTTY()
    assert progress_enabled(s)
    with Progress(4, "work", stream=s, min_interval=0.0, width=8) as bar:
        for _ in range(4):
            bar.update()
        assert bar.render().startswith("work: [########] 4/4")
    text = s.getvalue()
    assert "work: [##......] 1/4" in text and "4/4" in text
    assert "\n" not in text  # one terminal line, rewritten with \r
    last = text.rsplit("\r", 2)
    assert last[-1] == "" and last[-2].strip() == ""  # ends by blanking the line


def test_environment_switch_silences_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("OPTDESIGN_NO_PROGRESS", "1")
    s = FakeTTY()
    list(progress(range(3), stream=s))
    assert s.getvalue() == ""
