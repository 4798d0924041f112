"""What the window's environment holds must not crash it: a DISPLAY naming no server is one `error:`
line before Taichi's GLFW can end the process, and the panel's scene list takes whatever file names
the config's folder has. No window is opened here."""
import os
import socket

import pytest

from taichi_sph import display

from cli_helpers import error_line, taichi_sph, tiny_2d


def _free_display() -> int:
    """A display number with no X server on this machine (no socket, no TCP port)."""
    for n in range(97, 200):
        if not os.path.exists(f"{display.X11_SOCKETS}/X{n}"):
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", display.X11_TCP_BASE + n)) != 0:
                    return n
    pytest.skip("no free display number")


def test_a_display_with_no_server_is_named_whatever_its_form(monkeypatch, tmp_path):
    n = _free_display()
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    cases = {f":{n}": "no X server answers", f":{n}.0": "no X server answers",
             f"unix:{n}": "no X server answers", f"127.0.0.1:{n}": "no X server answers",
             f"[::1]:{n}": "no X server answers", f"{tmp_path}/sock:0": "no X server answers",
             "nonsense": "is not of the form", ":": "is not of the form", "host:99999": "no such port",
             "no-such-host.invalid:0": "no X server answers"}
    for value, expected in cases.items():
        monkeypatch.setenv("DISPLAY", value)
        problem = display.problem()
        assert problem is not None and expected in problem and "\n" not in problem, (value, problem)
    monkeypatch.delenv("DISPLAY")
    assert "neither DISPLAY nor WAYLAND_DISPLAY" in display.problem()
    monkeypatch.setenv("WAYLAND_DISPLAY", "wayland-97")
    assert "no Wayland compositor answers" in display.problem()
    # A listening socket is a display (the probe only connects).
    path = tmp_path / "X0"
    server = socket.socket(socket.AF_UNIX)
    server.bind(str(path))
    server.listen(1)
    try:
        monkeypatch.setenv("WAYLAND_DISPLAY", str(path))
        assert display.problem() is None
    finally:
        server.close()


def test_view_on_a_display_with_no_server_is_one_error_line(tmp_path):
    scene = tmp_path / "scene.toml"
    scene.write_text(tiny_2d())
    n = _free_display()
    line = error_line(taichi_sph("view", scene, "--record", tmp_path / "take.mp4",
                                 env={"DISPLAY": f":{n}", "WAYLAND_DISPLAY": ""}, timeout=60))
    assert f"DISPLAY=':{n}'" in line and "no X server answers" in line
    assert sorted(os.listdir(tmp_path)) == ["scene.toml"]  # refused: nothing left, no lock


def test_the_scene_list_takes_any_file_names(tmp_path):
    from taichi_sph.gui.app import MAX_SCENE_LABEL, MAX_SCENES, scene_files

    current = tmp_path / "current.toml"
    current.write_text(tiny_2d())
    names = [b"a%s%n##b", b"bad\xff\xfe", b"tab\there", b"new\nline", b"###", b" ", b"x" * 240,
             "caf\u00e9".encode(), b"-rf", b".hidden"]
    for name in names:
        with open(os.path.join(os.fsencode(tmp_path), name + b".toml"), "w") as f:
            f.write("[simulation]\n")
    (tmp_path / "folder.toml").mkdir()
    (tmp_path / "dangling.toml").symlink_to(tmp_path / "nowhere")
    (tmp_path / "loop.toml").symlink_to(tmp_path / "loop.toml")
    for k in range(100):
        (tmp_path / f"many_{k:03d}.toml").write_text("")
    scenes = scene_files(str(current))
    assert 0 < len(scenes) <= MAX_SCENES
    labels = [label for _, label in scenes]
    assert len(set(labels)) == len(labels)
    for path, label in scenes:
        label.encode("utf-8")  # what ImGui is handed: no surrogates
        assert label.isprintable() and label.strip() and "##" not in label
        assert len(label) <= MAX_SCENE_LABEL and os.path.isfile(path)
    assert "a%s%n#_b" in labels and "bad\ufffd\ufffd" in labels


def test_view_refuses_a_users_file_whatever_its_name_holds(tmp_path):
    # The names claimed are glob patterns inside outdir.py: a name with [, ] or * must match itself.
    from taichi_sph.errors import UserError
    from taichi_sph.gui.app import _output_folders

    for name in ("take[1].mp4", "a*b.npz", "q?.jsonl"):
        (tmp_path / name).write_text("the user's")
        (folder,) = _output_folders([(str(tmp_path / name), "--record")], overwrite=False)
        with pytest.raises(UserError, match="no taichi-sph run wrote it"):
            folder.check()
        assert (tmp_path / name).read_text() == "the user's"
