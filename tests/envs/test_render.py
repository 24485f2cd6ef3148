"""Tests for envs/render_ansi.py and envs/render_video.py (through envs/render.py): ANSI text,
GIF/MP4/PNG writing, and the early GL-backend check (envs/gl.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest
import torch
from render_helpers import EMPTY, N_KINDS, random_batch
from torchrl_sketch.envs import render as render_mod
from torchrl_sketch.envs.gl import check_gl_backend, find_gl_library
from torchrl_sketch.envs.render import (
    AGENT_GLYPHS,
    grid_ansi,
    grid_rgb,
    palette,
    rgb_to_ansi256,
    write_frames,
)

GLYPHS = "#TWFsSiGwgdpkarbhcBL"


# --------------------------------------------------------------------------- grid_ansi


def ansi_example() -> tuple[torch.Tensor, torch.Tensor]:
    grid = torch.full((6, 4), EMPTY)  # W = 6, H = 4
    grid[1, 3] = 8  # wood 'w' at x=1, top row
    grid[5, 0] = 0  # boundary '#' at x=5, bottom row
    return grid, torch.tensor([2, 1])


@pytest.mark.parametrize("direction", range(4))
def test_grid_ansi_agent_glyph(direction: int) -> None:
    grid, pos = ansi_example()
    text = grid_ansi(grid, pos, direction, GLYPHS, color=False)
    lines = text.split("\n")
    assert lines[4 - 1 - 1][2] == AGENT_GLYPHS[direction] == "v^<>"[direction]
    others = set("v^<>") - {AGENT_GLYPHS[direction]}
    assert not others & set(text)
    colored = grid_ansi(grid, pos, direction, GLYPHS)
    assert AGENT_GLYPHS[direction] in colored


def test_grid_ansi_layout_plain() -> None:
    grid, pos = ansi_example()
    text = grid_ansi(grid, pos, 3, GLYPHS, color=False)
    lines = text.split("\n")
    assert lines == [".w....", "......", "..>...", ".....#"]
    assert lines[4 - 1 - 3][1] == "w"  # (x=1, y=3) is on the first line
    assert lines[4 - 1 - 0][5] == "#"  # (x=5, y=0) is on the last line
    assert "\x1b[" not in text
    custom = grid_ansi(grid, pos, 3, {8: "W"}, n_kinds=N_KINDS, empty=" ", color=False)
    assert custom.split("\n") == [" W    ", "      ", "  >   ", "     ?"]


def test_grid_ansi_color_codes_match_palette() -> None:
    grid, pos = ansi_example()
    text = grid_ansi(grid, pos, 3, GLYPHS, color=True)
    code = rgb_to_ansi256(palette(N_KINDS)[8])
    assert f"\x1b[38;5;{code}mw\x1b[0m" in text
    plain = text
    for seq in {s.split("m")[0] + "m" for s in text.split("\x1b")[1:]}:
        plain = plain.replace("\x1b" + seq, "")
    assert plain == grid_ansi(grid, pos, 3, GLYPHS, color=False)


def test_grid_ansi_inventory_line() -> None:
    grid, pos = ansi_example()
    inv = torch.zeros(N_KINDS)
    inv[8] = 2
    inv[6] = 1
    names = [f"kind{k}" for k in range(N_KINDS)]
    names[6], names[8] = "iron", "wood"
    text = grid_ansi(grid, pos, 0, GLYPHS, inventory=inv, kind_names=names, color=False)
    lines = text.split("\n")
    assert len(lines) == 5
    assert lines[-1] == "iron:1 wood:2"
    by_glyph = grid_ansi(grid, pos, 0, GLYPHS, inventory=inv, color=False)
    assert by_glyph.split("\n")[-1] == "i:1 w:2"
    nothing = grid_ansi(grid, pos, 0, GLYPHS, inventory=torch.zeros(N_KINDS), color=False)
    assert nothing.split("\n")[-1] == "(empty)"
    assert len(grid_ansi(grid, pos, 0, GLYPHS, color=False).split("\n")) == 4


def test_grid_ansi_rejects_bad_input() -> None:
    grid, pos = ansi_example()
    with pytest.raises(ValueError, match="agent_dir"):
        grid_ansi(grid, pos, 5, GLYPHS)
    with pytest.raises(ValueError, match="grid value"):
        grid_ansi(grid + 30, pos, 0, GLYPHS)
    with pytest.raises(ValueError, match="single characters"):
        grid_ansi(grid, pos, 0, {0: "##"}, n_kinds=N_KINDS)


# --------------------------------------------------------------------------- write_frames


def make_frames(t: int = 5) -> torch.Tensor:
    grid, pos, direction, inv, _ = random_batch(t, seed=7)
    return grid_rgb(grid, pos, direction, inv, n_kinds=N_KINDS)


def test_write_frames_gif_round_trip(tmp_path: Path) -> None:
    frames = make_frames(5)
    out = write_frames(frames, tmp_path / "sub" / "run.gif", fps=5)
    assert out == [tmp_path / "sub" / "run.gif"]
    back = iio.imread(out[0], index=None)
    assert back.shape[0] == 5
    assert back.shape[1:3] == frames.shape[1:3]
    # A list of numpy images works as well.
    out2 = write_frames([f.numpy() for f in frames[:3]], tmp_path / "list.GIF")
    assert iio.imread(out2[0], index=None).shape[0] == 3


def test_write_frames_png_directory(tmp_path: Path) -> None:
    frames = make_frames(4)
    out = write_frames(frames, tmp_path / "frames")
    assert [p.name for p in out] == [f"frame_{i:03d}.png" for i in range(4)]
    assert sorted((tmp_path / "frames").iterdir()) == out
    for path, frame in zip(out, frames):
        assert np.array_equal(iio.imread(path), frame.numpy())
    # An existing directory is used as is, even with a dot in its name.
    existing = tmp_path / "run.v1"
    existing.mkdir()
    assert len(write_frames(frames.numpy(), existing)) == 4


def test_write_frames_rejects_bad_input(tmp_path: Path) -> None:
    frames = make_frames(2)
    with pytest.raises(ValueError, match=r"unknown suffix '\.avi'.*'\.mp4'"):
        write_frames(frames, tmp_path / "run.avi")
    with pytest.raises(ValueError, match="float32"):
        write_frames(frames.float(), tmp_path / "run.gif")
    with pytest.raises(ValueError, match=r"\(2, 138, 120\)"):
        write_frames(frames[..., 0].contiguous(), tmp_path / "x.gif")
    with pytest.raises(ValueError, match="frames\\[1\\]"):
        write_frames([frames[0], frames[1, :, :, :2]], tmp_path / "d")
    with pytest.raises(ValueError, match="empty"):
        write_frames([], tmp_path / "d")
    with pytest.raises(ValueError, match="fps"):
        write_frames(frames, tmp_path / "run.gif", fps=0)


def test_write_frames_mp4_round_trip(tmp_path: Path) -> None:
    frames = make_frames(5)  # (5, 138, 120, 3): even sides
    out = write_frames(frames, tmp_path / "sub" / "run.mp4", fps=5)
    assert out == [tmp_path / "sub" / "run.mp4"]
    back = iio.imread(out[0], plugin="FFMPEG", index=None)
    assert back.shape == tuple(frames.shape) and back.dtype == np.uint8
    # H.264 is lossy, but each frame comes back close to its own and unlike the others
    err = np.abs(back.astype(int) - frames.numpy().astype(int)).mean((1, 2, 3))
    assert (err < 12).all(), err
    other = np.abs(back[0].astype(int) - frames[1].numpy().astype(int)).mean()
    assert other > 3 * err[0]
    # odd sides get one more row / column (H.264 needs even sides); lists work too
    odd = [f.numpy()[:137, :119] for f in frames[:3]]
    back = iio.imread(write_frames(odd, tmp_path / "odd.MP4")[0], plugin="FFMPEG", index=None)
    assert back.shape == (3, 138, 120, 3)
    with pytest.raises(ValueError, match="MP4 frames must share one shape"):
        write_frames([frames[0], frames[1, :100]], tmp_path / "bad.mp4")


# --------------------------------------------------------------------------- GL backend check


def test_gl_check_names_the_variable_and_the_fix() -> None:
    with pytest.raises(ImportError, match=r"MUJOCO_GL='osmesa' asks MuJoCo for OSMesa") as err:
        check_gl_backend({"MUJOCO_GL": "osmesa"}, find=lambda name: None)
    text = str(err.value)
    assert "libOSMesa is not installed" in text and "apt-get install libosmesa6" in text
    assert "Unset MUJOCO_GL" in text and "MUJOCO_GL=egl" in text
    with pytest.raises(ImportError, match=r"PYOPENGL_PLATFORM='osmesa'"):
        check_gl_backend({"MUJOCO_GL": "OSMesa", "PYOPENGL_PLATFORM": "osmesa"}, lambda n: None)
    with pytest.raises(ImportError, match="libEGL is not installed.*libegl1"):
        check_gl_backend({"MUJOCO_GL": "egl"}, find=lambda name: None)
    asked = []
    check_gl_backend(
        {"MUJOCO_GL": "osmesa"}, find=lambda name: asked.append(name) or "libOSMesa.so"
    )
    assert asked == ["OSMesa"]

    def never(name: str) -> None:
        pytest.fail(f"looked up {name} where MuJoCo loads no GL library")

    for env in ({}, {"MUJOCO_GL": "glfw"}, {"PYOPENGL_PLATFORM": "osmesa"},
                {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "egl"}):  # fmt: skip
        check_gl_backend(env, find=never)


IMPORT = """
import sys
{patch}
try:
    import torchrl_sketch
except ImportError as e:
    print("ERROR", e)
print("torchrl.envs loaded:", "torchrl.envs" in sys.modules)
"""
# Loads envs/gl.py under its package name with a finder that finds nothing, so that the
# package's import picks it up: OSMesa then counts as missing even where it is installed.
PATCH = """
import importlib.util
spec = importlib.util.spec_from_file_location("torchrl_sketch.envs.gl", {path!r})
gl = importlib.util.module_from_spec(spec)
spec.loader.exec_module(gl)
gl.find_gl_library = lambda name: None
sys.modules["torchrl_sketch.envs.gl"] = gl
"""


def import_with_osmesa(patch: str) -> tuple[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    env["MUJOCO_GL"] = "osmesa"
    run = subprocess.run([sys.executable, "-c", IMPORT.format(patch=patch)], env=env,
                         capture_output=True, text=True, timeout=300)  # fmt: skip
    return run.stdout, run.stderr


@pytest.mark.skipif(find_gl_library("OSMesa") is not None, reason="OSMesa is installed here")
def test_missing_osmesa_fails_first_with_the_fix() -> None:
    out, err = import_with_osmesa("")
    assert "ERROR MUJOCO_GL='osmesa'" in out and "apt-get install libosmesa6" in out, out + err
    assert "torchrl.envs loaded: False" in out  # reported before TorchRL loads mujoco
    assert "glGetError" not in out + err


def test_missing_osmesa_fails_first_with_a_patched_finder() -> None:
    gl_path = Path(render_mod.__file__).with_name("gl.py")
    out, err = import_with_osmesa(PATCH.format(path=str(gl_path)))
    assert "ERROR MUJOCO_GL='osmesa'" in out and "torchrl.envs loaded: False" in out, out + err
