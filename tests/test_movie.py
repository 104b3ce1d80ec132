"""Movies of a run (pdem.movie): the MP4 reads back with one frame per snapshot taken,
shows the land and the leads, and a bad field is refused before anything is written."""

import shutil
from datetime import datetime

import h5py
import imageio_ffmpeg
import numpy as np
import pytest
from small_runs import run_file  # a 40-floe frozen cover around an island, 4 snapshots

from pdem import movie
from pdem.plotting import LAND_COLOR


@pytest.fixture(scope="module")
def land_run(tmp_path_factory):
    return run_file(tmp_path_factory, "land")


def frames(path):
    """The decoded frames of a movie, (n, height, width, 3) uint8."""
    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    return np.stack([np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in gen])


def near(img, rgb, tol=12):
    return int(np.all(np.abs(img.astype(int) - np.array(rgb)) <= tol, axis=-1).sum())


def test_one_frame_per_snapshot_taken_with_the_land_and_the_leads(land_run, tmp_path):
    out = movie.make_movie(land_run, tmp_path / "run.mp4", every=3, fps=5, dpi=60,
                           progress=False)
    assert out == tmp_path / "run.mp4" and not list(tmp_path.glob("*partial*"))
    n, secs = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert n == 2 and secs == pytest.approx(2 / 5)  # snapshots 0 and 3 of 4
    img = frames(out)
    assert img.shape[1] % 2 == 0 and img.shape[2] % 2 == 0
    grey = round(255 * float(LAND_COLOR))
    assert near(img[0], (grey, grey, grey), tol=4) > 20  # the island
    with h5py.File(land_run) as f:
        assert f["broken_bond/row_size"][0] == 0 < f["broken_bond/row_size"][3]
    h, w = img.shape[1:3]
    inside = img[:, h // 4:3 * h // 4, w // 5:3 * w // 5]  # within the basin's axes
    bright = [int((f.min(axis=-1) > 190).sum()) for f in inside]  # the leads are white
    assert bright[0] == 0 and bright[1] > 50  # leads opened by t = 300 s


def test_the_command_writes_every_snapshot_beside_the_run(land_run, tmp_path, capsys):
    run = tmp_path / "copy.h5"
    shutil.copy(land_run, run)
    assert movie.main([str(run), "--field", "speed", "--dpi", "30", "--fps", "4",
                       "--no-progress"]) == 0
    assert capsys.readouterr().out.strip() == str(tmp_path / "copy.mp4")
    assert imageio_ffmpeg.count_frames_and_secs(str(tmp_path / "copy.mp4"))[0] == 4


def test_an_unknown_field_is_refused_listing_the_fields(land_run, tmp_path, capsys):
    with pytest.raises(ValueError, match=r"'depth'.*choose one of thickness, area, speed, u, "):
        movie.make_movie(land_run, tmp_path / "a.mp4", field="depth")
    assert movie.main([str(land_run), "-o", str(tmp_path / "b.mp4"), "--field", "depth"]) == 2
    assert "choose one of" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"every = 0"):
        movie.make_movie(land_run, tmp_path / "a.mp4", every=0)
    no_bonds = tmp_path / "no_bonds.h5"
    shutil.copy(land_run, no_bonds)
    with h5py.File(no_bonds, "r+") as f:
        del f["bond"], f["broken_bond"]
    with pytest.raises(ValueError, match=r"no_bonds\.h5: field 'broken_bonds' needs a run "
                                         r"with bonds"):
        movie.make_movie(no_bonds, tmp_path / "a.mp4", field="broken_bonds")
    assert not list(tmp_path.glob("*.mp4"))


def test_the_time_label_gives_the_model_time_and_the_date():
    start = datetime(2024, 3, 1)
    assert movie._time_label(600.0, None) == "t = 600 s"
    assert (movie._time_label(5400.0, start)
            == "t = 5,400 s (1.50 h)   2024-03-01 01:30 UTC")
