"""`icidr movie`: a few frames of a small real validate run and of a continuum run."""

import numpy as np
import pytest
from PIL import Image

from icidr.cli import main as icidr_main


def _gif_frames(path):
    im = Image.open(path)
    out = []
    for k in range(im.n_frames):
        im.seek(k)
        out.append(np.asarray(im.convert("RGB"), dtype=float))
    return out


def test_validate_movie_has_one_frame_per_dump_frame_and_they_differ(small_validate,
                                                                     tmp_path, capsys):
    out = tmp_path / "fig8.gif"
    assert icidr_main(["movie", str(small_validate), "--out", str(out), "--quiet"]) == 0
    assert "5 frames" in capsys.readouterr().out
    frames = _gif_frames(out)
    assert len(frames) == 5  # t = 0, 0.5, 1, 1.5, 2
    h, w, _ = frames[0].shape
    left = slice(0, int(0.35 * w))  # the particle panel
    for a, b in zip(frames, frames[1:]):
        assert np.abs(a - b).mean() > 0.5  # the picture changes ...
        assert np.abs(a[:, left] - b[:, left]).mean() > 0.5  # ... the particles move
    assert icidr_main(["movie", str(small_validate), "--out", str(tmp_path / "x.avi")]) == 2
    assert "allowed are .gif or .mp4" in capsys.readouterr().err


def test_continuum_movie_gif_and_mp4(small_validate, tmp_path):
    imageio_ffmpeg = pytest.importorskip("imageio_ffmpeg")  # in the test extra
    nc = small_validate / "icidr_nz21.nc"
    gif = tmp_path / "c.gif"
    args = ["--quiet", "--max-frames", "6"]  # 6 of the 201 + 5 output times
    assert icidr_main(["movie", str(nc), "--out", str(gif), *args]) == 0
    frames = _gif_frames(gif)
    assert len(frames) == 6
    for a, b in zip(frames, frames[1:]):
        assert np.abs(a - b).mean() > 0.05  # the profiles (and the time label) move
    mp4 = tmp_path / "c.mp4"
    assert icidr_main(["movie", str(nc), "--out", str(mp4), *args, "--fps", "3"]) == 0
    n, secs = imageio_ffmpeg.count_frames_and_secs(str(mp4))
    assert n == 6 and secs == pytest.approx(2.0, abs=0.1)
