"""The memory estimate and the refusal of runs that would not fit (pdem.memory)."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pdem import memory
from pdem.config import PRESETS, apply_overrides, preset
from pdem.memory import MemoryLimitError, available, available_bytes, check, estimate

ROOT = Path(__file__).resolve().parent.parent


def _rss() -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise AssertionError("no VmRSS")


def test_a_billion_floes_is_refused_at_once():
    cfg = apply_overrides(preset("shear"), ["domain.n_floes=1000000000"])
    estimate(preset("shear"), 1, 1)  # the modules it imports on first use (pdem.cases)
    rss0 = _rss()
    t0 = time.perf_counter()
    with pytest.raises(MemoryLimitError) as err:
        check(cfg)
    assert time.perf_counter() - t0 < 0.5
    assert _rss() - rss0 < 20 * 2**20
    msg = str(err.value)
    e = estimate(cfg, 1, 1)
    assert f"{memory._gb(e['peak_per_rank'])} per rank" in msg
    assert "1,000,000,000 floes" in msg
    assert "--set parallel.memory_check=false" in msg
    assert "--set parallel.memory_limit=<bytes>" in msg
    assert "MemAvailable" in msg or "cgroup" in msg or "sysconf" in msg
    assert "\n" not in msg


@pytest.mark.parametrize("name", PRESETS)
def test_the_presets_fit_here(name):
    est = check(preset(name))
    assert est["peak_per_node"] < est["limit"]
    assert est["ranks_on_node"] == 1 and est["n_ranks"] == 1


def test_the_overrides():
    huge = apply_overrides(preset("shear"), ["domain.n_floes=1000000000"])
    est = check(apply_overrides(huge, ["parallel.memory_check=false"]))
    assert est["peak_per_rank"] > 1e12  # estimated all the same
    check(apply_overrides(huge, ["parallel.memory_limit=1e16"]))
    small = apply_overrides(preset("shear"), ["parallel.memory_limit=1e8"])
    with pytest.raises(MemoryLimitError, match=r"node has 0\.10 GB \(parallel\.memory_limit\)"):
        check(small)


def test_the_estimate_scales_as_the_set_up_does():
    cfg = apply_overrides(preset("ridging"), ["domain.n_floes=10000000",
                                              "parallel.field_parts=false"])
    one, many = estimate(cfg, 1, 1), estimate(cfg, 64, 16)
    # every rank builds the whole field: more ranks do not lower the set-up peak much
    assert many["peak_per_rank"] > 0.8 * one["peak_per_rank"]
    # built in parts (the default for this field): a rank tessellates 1/64 of it and a
    # band, and holds 40 B a floe of the whole field
    parts = estimate(apply_overrides(cfg, ["parallel.field_parts=true"]), 64, 16)
    assert parts["peak_per_rank"] < 0.2 * one["peak_per_rank"]
    assert parts["peak_per_rank"] > memory.MARGIN * memory.PART_PER_FLOE * 1e7
    assert parts["steady_per_rank"] == many["steady_per_rank"]
    assert many["peak_per_node"] == 16 * many["peak_per_rank"]
    # the time loop keeps n / P floes and a halo
    assert many["steady_per_rank"] < 0.2 * one["steady_per_rank"]
    assert 1e7 / 64 < many["local_floes"] < 1.5 * 1e7 / 64
    bonded = estimate(apply_overrides(preset("shear"), ["domain.n_floes=10000000"]), 1, 1)
    assert bonded["peak_per_rank"] > one["peak_per_rank"]
    assert estimate(preset("collision"), 1, 1)["n_floes"] == 2
    with pytest.raises(ValueError):
        estimate(cfg, 2, 3)


_CHILD = """
import json, sys
from pdem import cases
from pdem.bonds import freeze
from pdem.config import apply_overrides, preset
from pdem.simulation import Simulation
cfg = apply_overrides(preset(sys.argv[1]), ["domain.n_floes=20000"])
floes = cases.initial_floes(cfg)
b = cfg.bond
bonds = (freeze(floes, b.freeze_tolerance, b.weibull_modulus, cfg.domain.seed)
         if b.enabled else None)
sim = Simulation(floes, cfg, walls=cases.basin_walls(cfg), bonds=bonds)
sim.step()
sim.step()
# VmHWM, not ru_maxrss: Linux carries the parent's peak RSS into a forked child's
# ru_maxrss at exec, so under a large pytest process ru_maxrss reports the parent's
hwm = next(line for line in open("/proc/self/status") if line.startswith("VmHWM:"))
print(json.dumps(int(hwm.split()[1]) * 1024))
"""


@pytest.mark.parametrize("name", ["shear", "ridging"])
def test_the_estimate_bounds_the_measured_peak(name):
    """With bonds (shear) and without (ridging, whose coefficients issue 18 halved)."""
    p = subprocess.run([sys.executable, "-c", _CHILD, name], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    peak = json.loads(p.stdout.strip().splitlines()[-1])
    est = estimate(apply_overrides(preset(name), ["domain.n_floes=20000"]), 1, 1)
    assert peak <= est["peak_per_rank"] <= 3 * peak, (peak, est)


def _files(tmp_path, files: dict[str, str]) -> Path:
    for rel, text in files.items():
        p = tmp_path / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text)
    return tmp_path


MEMINFO = "MemTotal:       32000000 kB\nMemFree:         1000000 kB\nMemAvailable:   20000000 kB\n"
GiB = 2**30


def _avail(tmp_path, files, cgroup_line="0::/\n"):
    root = _files(tmp_path, {"meminfo": MEMINFO, "self_cgroup": cgroup_line, **files})
    return available(meminfo=root / "meminfo", cgroup_root=root / "cg",
                     proc_cgroup=root / "self_cgroup")


def test_available_reads_meminfo(tmp_path):
    got, source = _avail(tmp_path, {})
    assert got == 20000000 * 1024 and "MemAvailable" in source
    assert available_bytes(meminfo=tmp_path / "meminfo", cgroup_root=tmp_path / "cg",
                           proc_cgroup=tmp_path / "self_cgroup") == got


def test_available_cgroup_v2(tmp_path):
    files = {"cg/memory.max": f"{2 * GiB}\n", "cg/memory.current": f"{GiB}\n",
             "cg/memory.stat": f"anon 1\nfile 5\ninactive_file {GiB // 4}\n"}
    got, source = _avail(tmp_path, files)
    assert got == GiB + GiB // 4 and "cgroup v2" in source


def test_available_cgroup_v2_nested_and_unlimited(tmp_path):
    files = {"cg/memory.max": "max\n", "cg/job/memory.max": f"{3 * GiB}\n",
             "cg/job/memory.current": f"{GiB}\n", "cg/job/step/memory.max": "max\n",
             "cg/job/step/memory.current": f"{GiB // 2}\n"}
    got, source = _avail(tmp_path, files, "0::/job/step\n")
    assert got == 2 * GiB and "job" in source
    got, source = _avail(tmp_path / "b", {"cg/memory.max": "max\n",
                                          "cg/memory.current": "5\n"})
    assert "MemAvailable" in source


def test_available_cgroup_v1(tmp_path):
    files = {"cg/memory/slurm/job_7/memory.limit_in_bytes": f"{4 * GiB}\n",
             "cg/memory/slurm/job_7/memory.usage_in_bytes": f"{GiB}\n",
             "cg/memory/slurm/job_7/memory.stat": f"cache 9\ntotal_inactive_file {GiB}\n",
             "cg/memory/memory.limit_in_bytes": "9223372036854771712\n"}
    line = "5:cpuset:/\n4:memory:/slurm/job_7\n0::/\n"
    got, source = _avail(tmp_path, files, line)
    assert got == 4 * GiB and "cgroup v1" in source
    # a cgroup limit above MemAvailable does not raise it
    files["cg/memory/slurm/job_7/memory.limit_in_bytes"] = f"{100 * GiB}\n"
    got, source = _avail(tmp_path / "b", files, line)
    assert got == 20000000 * 1024 and "MemAvailable" in source


def test_available_falls_back_to_sysconf(tmp_path):
    got, source = available(meminfo=tmp_path / "none", cgroup_root=tmp_path / "none",
                            proc_cgroup=tmp_path / "none")
    assert source.startswith("os.sysconf") and got > 0
    assert got <= os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.mpi
def test_check_agrees_on_every_rank(comm, monkeypatch):
    size, rank = comm.Get_size(), comm.Get_rank()
    est = check(preset("shear"), comm)
    assert est["ranks_on_node"] == size  # one node here
    assert comm.allgather(est) == [est] * size
    # what the node has is read once per node: the first rank's number rules
    monkeypatch.setattr(memory, "available",
                        lambda: (1000, "fake") if rank == 0 else (10**15, "fake"))
    with pytest.raises(MemoryLimitError) as err:
        check(preset("shear"), comm)
    assert comm.allgather(str(err.value)) == [str(err.value)] * size
    assert f"{size} rank" in str(err.value)
    monkeypatch.setattr(memory, "available",
                        lambda: (10**15, "fake") if rank == 0 else (1000, "fake"))
    assert check(preset("shear"), comm)["limit"] == 10**15
