"""Ensembles of seeds (issue 15, part 5): the statistics, the statement on the means,
and the shear driver's ``--seeds``."""

import numpy as np
import pytest

from pdem import config
from pdem.ensemble import fraction_decreasing, seeds_of, series
from pdem.experiments import run


def records(values, dt=10.0):
    return [{"time": k * dt, "n": v} for k, v in enumerate(values)]


def test_series_gives_the_mean_spread_and_extremes_record_by_record():
    e = series([records([0, 2, 4]), records([0, 4, 8]), records([0, 3, 6, 9])], "n")
    np.testing.assert_array_equal(e.time, [0.0, 10.0, 20.0])  # to the shortest member
    np.testing.assert_array_equal(e.mean, [0.0, 3.0, 6.0])
    np.testing.assert_allclose(e.std, [0.0, 1.0, 2.0])  # sample standard deviation
    np.testing.assert_allclose(e.sem, e.std / np.sqrt(3))
    np.testing.assert_array_equal(e.low, [0, 2, 4])
    np.testing.assert_array_equal(e.high, [0, 4, 8])
    assert series([records([1, 2])], "n").std.tolist() == [0.0, 0.0]


def test_the_weaker_the_more_counts_the_records_with_anything_and_ties_at_zero():
    weak = series([records([0, 1, 3, 5, 5])], "n")
    mid = series([records([0, 0, 1, 5, 4])], "n")
    strong = series([records([0, 0, 0, 2, 0])], "n")
    # record 0 has nothing; 1, 2 and 4 hold (zeros tie); record 3 has 5 = 5: fails
    assert fraction_decreasing({4e3: weak, 6e3: mid, 8e3: strong}) == pytest.approx(3 / 4)
    assert fraction_decreasing({4e3: strong, 8e3: weak}) == 0.0
    assert seeds_of(3, 4) == [3, 4, 5, 6]
    with pytest.raises(ValueError):
        seeds_of(1, 0)


def test_the_weaker_cover_breaks_more_and_ridges_more_on_the_ensemble_means():
    """§3.3's statement, judged on 5 seeds of a 30 km cover: at 90 % of the records
    (with anything broken or ridged) the 4 kPa ensemble mean exceeds the 8 kPa one,
    while single seeds spread widely (some 4 kPa members do not ridge at all)."""
    runs = {}
    for sigma in (4e3, 8e3):
        runs[sigma] = [run(config.apply_overrides(config.preset("shear"), [
            "domain.n_floes=150", "domain.size=[30e3,30e3]", f"bond.sigma_n={sigma}",
            f"domain.seed={seed}", "time.t_end=600", "time.diagnostics_interval=10"]))
            for seed in seeds_of(1, 5)]
    for name in ("n_broken_bonds", "n_ridges"):
        ens = {s: series(r, name) for s, r in runs.items()}
        assert fraction_decreasing(ens) >= 0.9, name
    ridges = series(runs[4e3], "n_ridges")
    assert ridges.mean[-1] > 0 and ridges.low[-1] < ridges.mean[-1]


def test_the_shear_driver_runs_an_ensemble_and_reports_its_spread(tmp_path, capsys):
    from test_drivers import load_driver

    shear = load_driver("shear")
    out = tmp_path / "e.h5"
    argv = ["--seeds", "2", "--t-end", "100", "--quiet", "--output", str(out),
            "--set", "domain.n_floes=100", "--set", "domain.size=[30e3,30e3]",
            "--set", "bond.sigma_n=3e3"]
    assert shear.main(argv) == 0
    printed = capsys.readouterr().out
    for name in ("e_seed1.h5", "e_seed2.h5", "e_cover.png", "e_leads.png", "e_ridges.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert "ensemble of 2 seeds (1-2), mean ± std at the end:" in printed
    assert "[seed 2]" in printed
    assert shear.main([*argv[:2], "--restart", "x.h5", *argv[2:]]) == 2
    assert shear.main(["--seeds", "0", *argv[2:]]) == 2


def test_the_uniaxial_driver_runs_an_ensemble_and_reports_its_spread(tmp_path, capsys):
    from test_drivers import load_driver

    uniaxial = load_driver("uniaxial")
    out = tmp_path / "u.h5"
    argv = ["--seeds", "2", "--t-end", "200", "--quiet", "--output", str(out),
            "--set", "domain.n_floes=150", "--set", "domain.size=[40e3,40e3]"]
    assert uniaxial.main(argv) == 0
    printed = capsys.readouterr().out
    for name in ("u_seed1.h5", "u_seed2.h5", "u_fig9.png", "u_fig10.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    assert "ensemble of 2 seeds (1-2), mean ± std:" in printed
    assert "(paper §3.2), seed 2:" in printed
