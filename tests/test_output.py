"""HDF5 output: round trip, crash safety, diagnostics, and rank-independent files."""

import os
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import h5py
import numpy as np
import pytest

from pdem import config, output
from pdem import geometry as g
from pdem.floes import FloeSet
from pdem.output import OutputFile, open_diagnostics, open_output

N = 50
STATE = ("x", "y", "theta", "u", "v", "omega")
STATIC = {"thickness": "h", "area": "area", "mass": "mass", "inertia": "inertia",
          "floe_id": "floe_id"}
UNITS = {"x": "m", "y": "m", "theta": "rad", "u": "m s-1", "v": "m s-1", "omega": "rad s-1",
         "time": "seconds since 2000-01-01 00:00:00", "thickness": "m", "area": "m2",
         "mass": "kg", "inertia": "kg m2",
         "vertex_x": "m", "vertex_y": "m"}
TOML = config.dump(config.preset("collision"))


@pytest.fixture(scope="module")
def floes():
    th = np.linspace(0.5, 3.0, N)
    return FloeSet.from_field(g.voronoi_field((3000.0, 2000.0), n_floes=N, seed=5, thickness=th))


def state(k, n=N):
    """Snapshot k: full (n,) arrays of every state variable, all bits random."""
    rng = np.random.default_rng(100 + k)
    return {name: rng.normal(size=n) * 10.0 ** rng.integers(-3, 4) for name in STATE}


def diag(k):
    return {"time": 60.0 * k, "step": 10 * k, "kinetic_energy": 1.0 / (k + 3),
            "n_contacts": 7 * k, "wobble": np.float64(k) / 3.0}


def write_run(path, fs, owned, comm=None, n_snap=3, **kw):
    """Write static data, n_snap snapshots and diagnostics for the floes ``owned`` (indices)."""
    owned = np.asarray(owned, dtype=np.int64)
    off, verts = g.csr_take(fs.offsets, fs.body_verts, owned)
    attrs = {"config": TOML, "pdem_version": "0.1.0", "driver": "test"}
    with OutputFile(path, n_floes=fs.n, comm=comm, attrs=attrs, **kw) as w:
        w.write_static(fs.gid[owned], fs.h[owned], fs.area[owned], fs.mass[owned],
                       fs.inertia[owned], off, verts, fs.floe_id[owned])
        for k in range(n_snap):
            s = state(k)
            w.write_snapshot(60.0 * k, fs.gid[owned], *(s[n][owned] for n in STATE))
            w.write_diagnostics(diag(k))


def same_bits(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def assert_same_content(p, q):
    """Two output files hold the same arrays, bit for bit."""
    for opener in (open_output, open_diagnostics):
        a, b = opener(p), opener(q)
        assert sorted(a.variables) == sorted(b.variables)
        for name in a.variables:
            assert same_bits(a[name].values, b[name].values), name
            assert a[name].attrs == b[name].attrs, name
        assert a.attrs["config"] == b.attrs["config"]


# -- one rank -------------------------------------------------------------------


def test_round_trip(tmp_path, floes):
    path = tmp_path / "run.h5"
    write_run(path, floes, np.arange(N))
    assert path.exists() and not Path(f"{path}.partial").exists()
    ds = open_output(path)
    assert ds.sizes == {"time": 3, "floe": N, "vertex": len(floes.body_verts), "floe_offset": N + 1}
    assert same_bits(ds.time, 60.0 * np.arange(3))
    assert same_bits(ds.floe, np.arange(N))
    for k in range(3):
        for name, want in state(k).items():
            assert same_bits(ds[name].values[k], want), (k, name)
    for name, attr in STATIC.items():
        assert same_bits(ds[name].values, getattr(floes, attr)), name
    off = ds.vertex_offset.values
    assert same_bits(off, floes.offsets)
    xy = np.stack([ds.vertex_x.values, ds.vertex_y.values], axis=1)
    for i in range(N):
        body = floes.body_verts[floes.offsets[i]:floes.offsets[i + 1]]
        assert same_bits(xy[off[i]:off[i + 1]], body), i
    for name, unit in UNITS.items():
        assert ds[name].attrs["units"] == unit, name
    for name in ds.variables:
        assert ds[name].attrs["units"] and ds[name].attrs["long_name"], name
    assert ds.attrs["config"] == TOML
    assert config.dump(config.preset("collision")) == ds.attrs["config"]
    assert ds.attrs["pdem_version"] == "0.1.0" and ds.attrs["driver"] == "test"
    assert ds.attrs["n_ranks"] == 1 and ds.attrs["format"] == "pdem-output-1"
    assert ds.attrs["Conventions"] == "CF-1.10" and "created" in ds.attrs
    with h5py.File(path, "r") as f:  # plain h5py sees the documented layout
        assert f["snapshot/x"].shape == (3, N) and f["snapshot/x"].maxshape == (None, N)
        assert f["floe/vertex_xy"].shape == (len(floes.body_verts), 2)
        assert f["floe/floe_id"].dtype == np.int64


@pytest.fixture(params=["runs", "points"])
def selection(request, monkeypatch):
    """Scattered ids written as a union of hyperslab runs, or (many runs) as a point list."""
    if request.param == "points":
        monkeypatch.setattr(output, "_MAX_RUNS", 1)
    return request.param


def test_unwritten_floes_read_nan_and_no_snapshot_file(tmp_path, floes, selection):
    path = tmp_path / "run.h5"
    write_run(path, floes, np.arange(N), n_snap=0)
    ds = open_output(path)
    assert ds.sizes["time"] == 0 and ds.x.shape == (0, N)
    path2 = tmp_path / "some.h5"
    with OutputFile(path2, n_floes=N) as w:
        w.write_static(floes.gid, floes.h, floes.area, floes.mass, floes.inertia,
                       floes.offsets, floes.body_verts, floes.floe_id)
        s = state(0)
        keep = np.r_[0:7, 9, 12:30:3, 31:40]  # the others left the basin, say
        w.write_snapshot(1.0, keep, *(s[n][keep] for n in STATE))
    ds = open_output(path2)
    for name in STATE:
        assert same_bits(ds[name].values[0, keep], s[name][keep]), name
        assert np.all(np.isnan(np.delete(ds[name].values[0], keep))), name


def test_never_overwrites(tmp_path, floes):
    path = tmp_path / "run.h5"
    write_run(path, floes, np.arange(N))
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match="--overwrite") as e:
        OutputFile(path, n_floes=N)
    assert str(path) in str(e.value)
    assert path.read_bytes() == before
    assert not Path(f"{path}.partial").exists()


def child_env():
    """Environment of a child Python: finds pdem, and has no MPI job of its own (this
    process may run under mpirun)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "PMI_"))}
    env["PYTHONPATH"] = os.pathsep.join([str(Path(__file__).resolve().parents[1]),
                                         env.get("PYTHONPATH", "")])
    return env


def test_overwrite_keeps_old_file_until_close(tmp_path, floes):
    path = tmp_path / "run.h5"
    write_run(path, floes, np.arange(N))
    before = path.read_bytes()
    w = OutputFile(path, n_floes=N, overwrite=True)
    with pytest.raises(RuntimeError, match="boom"), w:
        w.write_static(floes.gid, floes.h, floes.area, floes.mass, floes.inertia,
                       floes.offsets, floes.body_verts, floes.floe_id)
        s = state(7)
        w.write_snapshot(5.0, floes.gid, *(s[n] for n in STATE))
        assert path.read_bytes() == before
        # another process can look at the running job's partial file (no file lock)
        peek = f"import pdem.output as o; print(o.open_output({str(w.partial)!r}).sizes['time'])"
        r = subprocess.run([sys.executable, "-c", peek], env=child_env(), capture_output=True,
                           text=True, timeout=120)
        assert r.returncode == 0 and r.stdout.strip() == "1", r.stderr
        raise RuntimeError("boom")
    assert path.read_bytes() == before
    assert open_output(path).sizes["time"] == 3
    partial = Path(f"{path}.partial")
    assert partial.exists()
    with h5py.File(partial, "r") as f:  # closed properly: readable, holds the snapshot
        assert same_bits(f["snapshot/x"][0], s["x"])
    # a successful overwrite replaces the file at close, and removes the partial
    write_run(path, floes, np.arange(N), n_snap=1, overwrite=True)
    assert open_output(path).sizes["time"] == 1
    assert not partial.exists()


KILLED = textwrap.dedent("""
    import os, signal, sys
    import numpy as np
    from pdem.output import OutputFile
    sq = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    w = OutputFile(sys.argv[1], n_floes=2, overwrite=True)
    w.write_static([0, 1], [1.0, 2.0], [4.0, 4.0], [1.0, 2.0], [3.0, 4.0], [0, 4, 8],
                   np.concatenate([sq, 2 * sq]), [0, 1])
    for k in range(3):
        w.write_snapshot(float(k), [0, 1], *([k, k + 0.5] for _ in range(6)))
        w.write_diagnostics({"time": float(k), "step": k})
    os.kill(os.getpid(), signal.SIGKILL)
""")


def test_kill_mid_run_keeps_earlier_file(tmp_path, floes):
    path = tmp_path / "run.h5"
    write_run(path, floes, np.arange(N))
    before = path.read_bytes()
    r = subprocess.run([sys.executable, "-c", KILLED, str(path)], env=child_env(),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == -9, r.stderr
    assert path.read_bytes() == before
    assert open_output(path).sizes["time"] == 3
    partial = Path(f"{path}.partial")
    assert partial.exists()
    ds = open_output(partial)  # flushed after every snapshot: readable up to the last one
    assert same_bits(ds.time, np.arange(3.0))
    assert same_bits(ds.x[:, 1], np.arange(3) + 0.5)


def test_diagnostics(tmp_path, floes):
    path = tmp_path / "run.h5"
    with OutputFile(path, n_floes=N, units={"wobble": "m s-2"}) as w:
        with pytest.raises(ValueError, match="'time'"):
            w.write_diagnostics({"step": 1})
        for k in range(4):
            w.write_diagnostics(diag(k))
        with pytest.raises(ValueError, match=r"missing \['wobble'\], unexpected \['zz'\]"):
            w.write_diagnostics({**{k: v for k, v in diag(4).items() if k != "wobble"}, "zz": 1.0})
        with pytest.raises(TypeError, match="n_contacts"):
            w.write_diagnostics({**diag(4), "n_contacts": 2.5})
        w.write_diagnostics({**diag(4), "kinetic_energy": 2})  # an int into a float series
        w.write_diagnostics(diag(5))
    d = open_diagnostics(path)
    assert d.sizes == {"time": 6}
    assert same_bits(d.time, 60.0 * np.arange(6))
    assert same_bits(d.step, 10 * np.arange(6))
    assert d.step.dtype == np.int64 and d.n_contacts.dtype == np.int64
    assert d.kinetic_energy.dtype == np.float64 and d.wobble.dtype == np.float64
    assert d.kinetic_energy.values[4] == 2.0
    want = {"time": "seconds since 2000-01-01 00:00:00", "step": "1", "kinetic_energy": "J",
            "n_contacts": "1", "wobble": "m s-2"}
    assert {n: d[n].attrs["units"] for n in d.variables} == want
    assert d.attrs["format"] == "pdem-output-1"
    # a series the unit table does not know is dimensionless
    path2 = tmp_path / "run2.h5"
    with OutputFile(path2, n_floes=1) as w:
        w.write_diagnostics({"time": 0.0, "mystery": 1.0})
    assert open_diagnostics(path2).mystery.attrs["units"] == "1"
    assert output.DIAGNOSTIC_UNITS["normal_force"] == "N"


def test_no_diagnostics(tmp_path, floes):
    path = tmp_path / "run.h5"
    write_run(path, floes, np.arange(N), n_snap=0)
    d = open_diagnostics(path)
    assert d.sizes == {"time": 0} and not d.data_vars


def test_reader_errors(tmp_path, floes):
    missing = tmp_path / "nope.h5"
    with pytest.raises(FileNotFoundError, match=r"nope\.h5"):
        open_output(missing)
    with pytest.raises(FileNotFoundError, match=r"nope\.h5"):
        open_diagnostics(missing)
    text = tmp_path / "text.h5"
    text.write_text("hello")
    with pytest.raises(ValueError, match=r"text\.h5 is not a pdem output"):
        open_output(text)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f["x"] = 1.0
    with pytest.raises(ValueError, match=r"other\.h5 is not a pdem output: missing root attribute"):
        open_output(other)
    # a writer that never wrote its static data: says which dataset is missing
    partial = tmp_path / "bare.h5"
    OutputFile(partial, n_floes=3).close()
    with pytest.raises(ValueError, match=r"bare\.h5.*/floe/thickness"):
        open_output(partial)


def test_writer_errors(tmp_path, floes, monkeypatch):
    w = OutputFile(tmp_path / "a.h5", n_floes=N)
    s = state(0)
    with pytest.raises(ValueError, match="strictly increasing"):
        w.write_snapshot(0.0, [3, 2], *(s[n][:2] for n in STATE))
    with pytest.raises(ValueError, match="strictly increasing"):
        w.write_snapshot(0.0, [N], *(s[n][:1] for n in STATE))
    with pytest.raises(ValueError, match="shape"):
        w.write_snapshot(0.0, [1, 2], *(s[n][:3] for n in STATE))
    owned = np.arange(N - 1)  # the last floe has no owner
    off, verts = g.csr_take(floes.offsets, floes.body_verts, owned)
    with pytest.raises(ValueError, match=f"owned by no rank.*gid {N - 1}"):
        w.write_static(owned, floes.h[owned], floes.area[owned], floes.mass[owned],
                       floes.inertia[owned], off, verts, floes.floe_id[owned])
    w.close()
    w.close()  # a second close does nothing
    with pytest.raises(ValueError, match="closed"):
        w.write_snapshot(0.0, [1], *(s[n][:1] for n in STATE))
    with pytest.raises(ValueError, match="n_floes"):
        OutputFile(tmp_path / "b.h5", n_floes=0)
    # several ranks with a serial h5py: a clear message naming the fix
    monkeypatch.setattr(output.h5py, "get_config", lambda: types.SimpleNamespace(mpi=False))
    fake = types.SimpleNamespace(Get_size=lambda: 2, Get_rank=lambda: 0)
    with pytest.raises(RuntimeError, match="make setup"):
        OutputFile(tmp_path / "c.h5", n_floes=N, comm=fake)


# -- many ranks: the same file whatever the number of ranks --------------------


def owned_by(how, rank, size):
    gid = np.arange(N)
    if how == "modulo":
        return gid[gid % size == rank]
    if how == "stripes":  # runs of 4 ids
        return gid[gid // 4 % size == rank]
    if how == "blocks":
        return np.array_split(gid, size)[rank]
    return gid if rank == 0 else gid[:0]  # "rank0": the other ranks own nothing


@pytest.mark.mpi
@pytest.mark.parametrize("how", ["modulo", "stripes", "blocks", "rank0"])
def test_parallel_file_equals_serial_file(mpi_tmp_path, comm, floes, how, selection):
    rank, size = comm.Get_rank(), comm.Get_size()
    par, ref = (mpi_tmp_path / f"{kind}-{how}-{selection}.h5" for kind in ("par", "ref"))
    write_run(par, floes, owned_by(how, rank, size), comm=comm)
    if rank == 0:
        write_run(ref, floes, np.arange(N))  # one rank, no communicator
    comm.Barrier()
    assert not Path(f"{par}.partial").exists()
    assert_same_content(par, ref)
    assert open_output(par).attrs["n_ranks"] == size
    assert open_diagnostics(par).attrs["n_ranks"] == size
    comm.Barrier()


@pytest.mark.mpi
def test_parallel_never_overwrites(mpi_tmp_path, comm, floes):
    path = mpi_tmp_path / "run.h5"
    write_run(path, floes, owned_by("blocks", comm.Get_rank(), comm.Get_size()), comm=comm)
    before = path.read_bytes()
    comm.Barrier()
    with pytest.raises(FileExistsError, match="--overwrite"):  # on every rank alike
        OutputFile(path, n_floes=N, comm=comm)
    comm.Barrier()
    assert path.read_bytes() == before
    write_run(path, floes, owned_by("modulo", comm.Get_rank(), comm.Get_size()), comm=comm,
              n_snap=1, overwrite=True)
    assert open_output(path).sizes["time"] == 1
    comm.Barrier()
