"""Tests of pdem.cli: the shared driver command line."""

import argparse
import dataclasses
import io
from pathlib import Path

import pytest

from pdem import cli, config


@pytest.fixture(autouse=True)
def _in_tmp(tmp_path, monkeypatch):
    """Run each test in its own directory (relative output paths land there)."""
    monkeypatch.chdir(tmp_path)


def run(argv, preset="shear", name="shear", **kw):
    return cli.parse("a test driver", preset, argv, name=name, **kw)


def fails(capsys, argv, **kw):
    """Parse ``argv`` expecting exit status 2; return the stderr text."""
    with pytest.raises(SystemExit) as exc:
        run(argv, **kw)
    assert exc.value.code == 2
    out, err = capsys.readouterr()
    assert out == ""
    return err


def one_error_line(err, prog="shear"):
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith(f"{prog}: error: ")
    return lines[0]


# ------------------------------------------------------------------------ defaults


def test_defaults_are_the_preset():
    args, cfg = run([])
    ref = config.preset("shear")
    out = dataclasses.replace(ref.output, path="output/shear.h5")
    assert cfg == dataclasses.replace(ref, output=out)
    assert args.output == Path("output/shear.h5") and isinstance(args.output, Path)
    assert args.config is None and args.set == [] and args.t_end is None
    assert not args.quiet and not args.overwrite
    assert args.name == "shear" and args.preset == "shear"


def test_output_default_follows_the_name():
    args, cfg = run([], preset="ridging", name="my_run")
    assert args.output == Path("output/my_run.h5")
    assert cfg.output.path == "output/my_run.h5"
    assert cfg.name == "ridging" and cfg.wind.direction_deg == 270.0


def test_name_defaults_to_the_script_stem(monkeypatch):
    monkeypatch.setattr("sys.argv", ["drivers/uniaxial.py"])
    args, _ = cli.parse("d", "ridging", [])
    assert args.name == "uniaxial" and args.output == Path("output/uniaxial.h5")
    monkeypatch.setattr("sys.argv", ["-c"])
    args, _ = cli.parse("d", "ridging", [])
    assert args.name == "ridging"


def test_output_option(tmp_path):
    args, cfg = run(["--output", "runs/a.h5"])
    assert args.output == Path("runs/a.h5") and cfg.output.path == "runs/a.h5"


# ---------------------------------------------------------------- --set and --t-end


def test_set_and_t_end_are_applied():
    args, cfg = run(["--set", "domain.n_floes=500", "--set", "bond.sigma_n=30e3",
                     "--t-end", "2500"])
    assert cfg.domain.n_floes == 500 and cfg.bond.sigma_n == 30e3
    assert cfg.time.t_end == 2500.0 and args.t_end == 2500.0


def test_t_end_wins_over_set():
    _, cfg = run(["--t-end", "60", "--set", "time.t_end=99"])
    assert cfg.time.t_end == 60.0


@pytest.mark.parametrize("value", ["0", "-5", "nan", "inf"])
def test_bad_t_end_exits_2(capsys, value):
    line = one_error_line(fails(capsys, ["--t-end", value]))
    assert "time.t_end" in line and "--t-end" in line


def test_non_numeric_t_end_exits_2(capsys):
    err = fails(capsys, ["--t-end", "soon"])
    assert "--t-end" in err and "error" in err


def test_bad_key_exits_2_naming_the_key(capsys):
    line = one_error_line(fails(capsys, ["--set", "ice.thicknes=2"]))
    assert "ice.thicknes" in line and "ice.thickness" in line and "--set" in line


def test_bad_value_exits_2_naming_the_key(capsys):
    line = one_error_line(fails(capsys, ["--set", "contact.k_np=-1"]))
    assert "contact.k_np" in line and "-1" in line


def test_malformed_set_exits_2(capsys):
    line = one_error_line(fails(capsys, ["--set", "domain.n_floes"]))
    assert "domain.n_floes" in line


def test_unknown_option_exits_2(capsys):
    err = fails(capsys, ["--frobnicate"])
    assert "--frobnicate" in err


# ------------------------------------------------------------------------ --config


def write(path, text):
    path.write_text(text, encoding="utf-8")
    return path


def test_config_file_over_the_preset_then_set(tmp_path):
    f = write(tmp_path / "run.toml", "[bond]\nsigma_n = 70e3\n[time]\nt_end = 500.0\n"
                                     "[domain]\nn_floes = 300\n")
    args, cfg = run(["--config", str(f), "--set", "domain.n_floes=200"])
    assert args.config == f
    assert cfg.bond.sigma_n == 70e3 and cfg.time.t_end == 500.0
    assert cfg.domain.n_floes == 200                      # --set after the file
    assert cfg.bond.enabled and cfg.wind.kind == "shear"  # the rest is the shear preset
    assert args.output == Path("output/shear.h5")


def test_config_file_with_its_own_preset_key(tmp_path):
    f = write(tmp_path / "r.toml", 'preset = "shear"\n[ice]\nthickness = 2.0\n')
    _, cfg = run(["--config", str(f)])
    assert cfg.ice.thickness == 2.0 and cfg.bond.enabled


def test_config_file_with_a_conflicting_preset_exits_2(tmp_path, capsys):
    f = write(tmp_path / "r.toml", 'preset = "ridging"\n')
    line = one_error_line(fails(capsys, ["--config", str(f)]))
    assert "r.toml" in line and "preset" in line


def test_config_file_output_path_is_used(tmp_path):
    f = write(tmp_path / "o.toml", '[output]\npath = "elsewhere/x.h5"\n')
    args, cfg = run(["--config", str(f)])
    assert args.output == Path("elsewhere/x.h5")
    args, _ = run(["--config", str(f), "--set", "output.path=y.h5"])
    assert args.output == Path("y.h5")
    args, cfg = run(["--config", str(f), "--output", "z.h5"])
    assert args.output == Path("z.h5") and cfg.output.path == "z.h5"


def test_set_output_path_is_used():
    args, cfg = run(["--set", "output.path=runs/b.h5"])
    assert args.output == Path("runs/b.h5") and cfg.output.path == "runs/b.h5"


def test_missing_config_file_exits_2_naming_it(tmp_path, capsys):
    line = one_error_line(fails(capsys, ["--config", "no/such/file.toml"]))
    assert "no/such/file.toml" in line


def test_bad_key_in_config_file_exits_2_naming_file_and_key(tmp_path, capsys):
    f = write(tmp_path / "bad.toml", "[contact]\nk_nee = 1.0\n")
    line = one_error_line(fails(capsys, ["--config", str(f)]))
    assert "bad.toml" in line and "contact.k_nee" in line


def test_invalid_toml_exits_2(tmp_path, capsys):
    f = write(tmp_path / "broken.toml", "[ice\nthickness = \n")
    line = one_error_line(fails(capsys, ["--config", str(f)]))
    assert "broken.toml" in line and "TOML" in line


# ---------------------------------------------------------------------- --overwrite


def test_existing_output_needs_overwrite(tmp_path, capsys):
    out = tmp_path / "out.h5"
    out.write_bytes(b"old")
    line = one_error_line(fails(capsys, ["--output", str(out)]))
    assert "out.h5" in line and "--overwrite" in line
    args, _ = run(["--output", str(out), "--overwrite"])
    assert args.overwrite and args.output == out
    assert out.read_bytes() == b"old"  # parsing never touches it


def test_output_that_is_a_directory_exits_2(tmp_path, capsys):
    (tmp_path / "d").mkdir()
    line = one_error_line(fails(capsys, ["--output", "d", "--overwrite"]))
    assert "directory" in line


# ------------------------------------------------------------ driver's own options


def test_add_arguments():
    def extra(p: argparse.ArgumentParser):
        p.add_argument("--plot", action="store_true")

    args, _ = run(["--plot", "--quiet"], add_arguments=extra)
    assert args.plot and args.quiet
    args, _ = run([], add_arguments=extra)
    assert not args.plot


# --------------------------------------------------------- progress and announcement


class _Rank:
    def __init__(self, rank):
        self.rank = rank

    def Get_rank(self):
        return self.rank


class _Stdout(io.StringIO):
    def __init__(self, tty):
        super().__init__()
        self.tty = tty

    def isatty(self):
        return self.tty


def test_progress_enabled(monkeypatch):
    loud, _ = run([])
    quiet, _ = run(["--quiet"])
    monkeypatch.setattr("sys.stderr", _Stdout(True))
    assert cli.progress_enabled(loud)
    assert not cli.progress_enabled(quiet)
    assert not cli.progress_enabled(loud, comm=_Rank(1))
    monkeypatch.setattr("sys.stderr", _Stdout(False))
    assert not cli.progress_enabled(loud)


def test_no_bar_when_stderr_is_redirected_even_if_stdout_is_a_terminal(monkeypatch):
    """Under mpirun a rank's stdout is a pty even with the job's output in a file; the
    bar (drawn on stderr) must then stay off, or it floods the log (issue 14, item 9)."""
    loud, _ = run([])
    monkeypatch.setattr("sys.stdout", _Stdout(True))
    monkeypatch.setattr("sys.stderr", _Stdout(False))
    assert not cli.progress_enabled(loud)


def test_announce_output(capsys):
    from pdem import log

    log.configure()  # what the entry points do (cli.parse): the messages as lines on stdout
    cli.announce_output(Path("output/shear.h5"))
    assert capsys.readouterr().out == "output written to output/shear.h5\n"
    cli.announce_output("output/shear.h5", comm=_Rank(1))
    assert capsys.readouterr().out == ""


def test_errors_print_on_rank_0_only(monkeypatch, capsys):
    monkeypatch.setattr(cli, "_rank", lambda comm=None: 1)
    assert fails(capsys, ["--set", "ice.thicknes=2"]) == ""
    assert fails(capsys, ["--bogus"]) == ""
    with pytest.raises(SystemExit) as exc:
        run(["--help"])
    assert exc.value.code == 0 and capsys.readouterr() == ("", "")


@pytest.mark.mpi
def test_every_rank_exits_when_one_rank_fails(comm, capsys):
    rank, size = comm.Get_rank(), comm.Get_size()
    argv = ["--set", "ice.thicknes=2"] if rank == size - 1 else []
    err = fails(capsys, argv)
    if rank == 0:
        line = one_error_line(err)
        assert "ice.thicknes" in line
        assert (f"rank {size - 1}: " in line) == (size > 1)
    else:
        assert err == ""


@pytest.mark.mpi
def test_every_rank_parses_the_same(comm):
    args, cfg = run(["--set", "domain.n_floes=321", "--t-end", "10"])
    assert comm.allgather((vars(args), cfg)) == [(vars(args), cfg)] * comm.Get_size()


def test_help_exits_0(capsys):
    with pytest.raises(SystemExit) as exc:
        run(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for opt in ("--config", "--set", "--t-end", "--output", "--quiet", "--overwrite"):
        assert opt in out
