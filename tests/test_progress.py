"""The progress display: a bar on a terminal, plain lines otherwise, nothing when quiet."""
import io

from taichi_sph.progress import Progress


class Terminal(io.StringIO):
    def isatty(self):
        return True


def drive(stream, **kwargs):
    p = Progress(100, label="scene", stream=stream, **kwargs)
    for done in range(0, 101, 10):
        p.update(done, f"t = {done / 100:.2f} s", work=1000 * done, work_unit="particle-steps")
    p.close(100, "t = 1.00 s", work_unit="particle-steps")
    return stream.getvalue()


def test_a_terminal_gets_a_bar_redrawn_in_place():
    text = drive(Terminal())
    assert text.startswith("\r") and text.endswith("\n") and text.count("\n") == 1
    last = text.rsplit("\r\033[K", 1)[1]
    assert "scene" in last and "100.0%" in last and "t = 1.00 s" in last and "took" in last
    assert "█" in last


def test_a_log_gets_plain_lines_with_rate_and_eta():
    text = drive(io.StringIO(), line_seconds=0.0)
    lines = text.splitlines()
    assert "\r" not in text and len(lines) >= 10
    assert all(line.startswith("scene: ") for line in lines)
    assert any("ETA" in line and "particle-steps/s" in line for line in lines[1:-1])
    assert "took" in lines[-1]


def test_a_log_is_not_flooded():
    text = drive(io.StringIO(), line_seconds=3600.0)
    assert len(text.splitlines()) == 1  # only the final line


def test_quiet_prints_nothing():
    assert drive(Terminal(), quiet=True) == "" and drive(io.StringIO(), quiet=True) == ""
