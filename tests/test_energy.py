"""The energy-conserving contact conserves energy at the step pdem picks (issue 15).

Two or three 30 km square floes, 0.25 m thick, closing at 0.25 m/s, with the
elastic contact alone (contact.elastic = energy, contact.energy_length = 30 m, no
dashpot, friction, ridging or drag) and the default adaptive step: the kinetic
energy after the contacts must equal the one before to 0.1 %, and the error must
shrink at second order with the step (docs/model.md §5). The energies are taken
before and after the contacts, where no force acts, so the half-step velocities are
the velocities. The error of one run depends on where the contacts' onsets fall
within a step (it changes sign from one onset to the next), so the order is fitted
to the root mean square over a few initial gaps (onset phases), against the mean
step of the steps in contact.
"""

import numpy as np
import pytest

from pdem import config
from pdem.cases import energy_collision
from pdem.checkpoint import read_checkpoint
from pdem.simulation import IterationInterval, Simulation

SIDE = 30e3
ELASTIC = ["contact.elastic=energy", "contact.energy_length=30", "contact.eta=0", "contact.mu=0",
           "contact.ridging=false", "drag.enabled=false", "drag.coriolis=false",
           "time.integrator=verlet"]  # the second-order varying step (docs/model.md §5)
T_END = {"headon": 8.0, "offset": 12.0, "three": 30.0}  # s: every contact over by then
GAPS = (0.3, 0.5, 0.7, 0.9)  # m between the faces at t = 0: four onset phases
SAFETY = (0.2, 0.1, 0.05)
CASES = ("headon", "offset", "three")


def floes(kind, gap):
    """The case's floes (pdem.cases.energy_collision)."""
    return energy_collision(kind, gap, SIDE)


def kinetic(f):
    return 0.5 * (np.dot(f.mass, f.u**2 + f.v**2) + np.dot(f.inertia, f.omega**2))


def elastic_config(*items):
    return config.apply_overrides(config.Config(), [*ELASTIC, *items])


def collide(kind, gap, dt_safety=None):
    """(relative change of the kinetic energy, steps with a contact, their mean step);
    dt_safety None: the default."""
    cfg = elastic_config(*([] if dt_safety is None else [f"time.dt_safety={dt_safety}"]))
    f = floes(kind, gap)
    sim = Simulation(f, cfg)
    e0 = kinetic(f)
    steps = []
    sim.add_callback(lambda s: steps.append(s.dt_prev) if s.contact_stats.n_contacts else None,
                     IterationInterval(1))
    sim.run(T_END[kind], progress=False)
    assert sim.contact_stats.n_contacts == 0 and steps  # they met, and parted
    return (kinetic(sim.floes) - e0) / e0, len(steps), float(np.mean(steps))


@pytest.fixture(scope="module")
def sweeps():
    """kind -> (errors [safety, gap], mean steps in contact [safety, gap])."""
    out = {}
    for kind in CASES:
        res = [[collide(kind, g, s) for g in GAPS] for s in SAFETY]
        out[kind] = (np.array([[r[0] for r in row] for row in res]),
                     np.array([[r[2] for r in row] for row in res]))
    return out


def test_the_default_step_is_a_fifth_of_the_critical_one():
    assert config.Config().time.dt_safety == 0.2  # what "the default step" means below


@pytest.mark.parametrize("kind", CASES)
def test_kinetic_energy_is_kept_to_0_1_percent_at_the_default_step(kind):
    for gap in GAPS:
        err, steps, _ = collide(kind, gap)
        assert steps > 20  # a contact resolved by tens of steps
        assert abs(err) < 1e-3, (gap, err)


@pytest.mark.parametrize("kind", CASES)
def test_the_energy_error_converges_at_second_order(kind, sweeps):
    err, dt = sweeps[kind]
    rms = np.sqrt(np.mean(err**2, axis=1))
    step = dt.mean(axis=1)
    assert np.all(np.diff(step) < 0) and np.all(np.diff(rms) < 0)
    order = np.polyfit(np.log(step), np.log(rms), 1)[0]
    assert order >= 1.8, (rms, step, order)


def test_the_step_holds_through_an_elastic_collision():
    """The approach bound of a pair in contact keeps its closing speed at onset
    (pdem.kernels.forces._held_speed): the step does not grow while the contact
    stores the kinetic energy and shrink again as it gives it back."""
    cfg = elastic_config()
    sim = Simulation(floes("headon", 0.5), cfg)
    log = []  # (step taken, in contact)
    sim.add_callback(lambda s: log.append((s.dt_prev, s.contact_stats.n_contacts > 0)),
                     IterationInterval(1))
    sim.run(T_END["headon"], progress=False)
    dt = np.array([d for d, _ in log[1:]])
    touching = np.array([c for _, c in log[1:]])
    before = dt[np.argmax(touching) - 1]  # the last step before the contact
    assert touching.sum() > 20
    assert np.all(np.abs(dt[touching] / before - 1.0) < 0.02)


def test_a_restart_within_a_contact_has_the_same_bits(tmp_path):
    """The kick needs the last step and the approach bound the held speed: both are
    in the checkpoint, so a run restarted mid-contact continues bit for bit."""
    cfg = elastic_config()
    ref = Simulation(floes("three", 0.5), cfg)
    ref.enable_checkpoints(tmp_path / "run.h5", signals=False)
    ref.run(5.5, progress=False)  # a step cut short at 5.5 s, two contacts
    assert ref.contact_stats.n_contacts == 2 and ref.dt_prev != ref.dt
    path = ref.write_checkpoint()
    ref.run(T_END["three"], progress=False)
    ck = read_checkpoint(path)
    sim = Simulation(ck.floes, cfg)
    sim.restore(ck)
    sim.run(T_END["three"], progress=False)
    assert sim.iteration == ref.iteration
    for k in ("x", "y", "theta", "u", "v", "omega"):
        np.testing.assert_array_equal(getattr(sim.floes, k), getattr(ref.floes, k), err_msg=k)


def test_with_a_fixed_step_the_two_integrators_are_the_same_bits():
    """time.integrator only changes what a varying step does: with time.dt fixed the
    kick is dt in both, and the approach bound does not set the step."""
    runs = []
    for kind in ("leapfrog", "verlet"):
        cfg = config.apply_overrides(config.Config(), [*ELASTIC, f"time.integrator={kind}",
                                                       "time.dt=0.05"])
        sim = Simulation(floes("offset", 0.5), cfg)
        sim.run(T_END["offset"], progress=False)
        f = sim.floes
        runs.append(np.concatenate([f.x, f.y, f.theta, f.u, f.v, f.omega]))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_leapfrog_loses_energy_at_a_varying_step():
    """Why verlet exists: with the old kick of dt(n) (time.integrator = leapfrog, the
    field presets' integrator) the head-on contact loses far more than 0.1 % at the
    default step (the issue measured 4.8 %)."""
    cfg = config.apply_overrides(config.Config(), [*ELASTIC[:-1], "time.integrator=leapfrog"])
    sim = Simulation(floes("headon", 0.5), cfg)
    e0 = kinetic(sim.floes)
    sim.run(T_END["headon"], progress=False)
    assert abs(kinetic(sim.floes) / e0 - 1) > 0.01


@pytest.mark.parametrize("kind", CASES)
def test_the_default_configuration_keeps_the_energy_to_0p1_percent(kind):
    """The issue's check as a new user makes it: nothing but the elastic case's own
    settings, so the integrator and the step are pdem's defaults."""
    cfg = config.apply_overrides(config.Config(), ELASTIC[:-1])
    assert cfg.time.integrator == "verlet"
    sim = Simulation(floes(kind, 0.5), cfg)
    e0 = kinetic(sim.floes)
    sim.run(T_END[kind], progress=False)
    assert abs(kinetic(sim.floes) / e0 - 1) < 1e-3
