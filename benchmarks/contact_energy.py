"""Energy conservation of the elastic contact at the adaptive step (issue 15).

Two or three 30 km square floes, 0.25 m thick, closing at 0.25 m/s, with the
energy-conserving contact alone (contact.elastic = energy, energy_length = 30 m, no
dashpot, no friction, no ridging, no drag): the kinetic energy after the contacts should equal
the one before. For each case and time.dt_safety (or fixed time.dt) this prints the
steps with a contact, their mean and range, and the relative change of the kinetic
energy, measured before and after the contacts where no force acts (so the
half-step velocities are the velocities); with several --gaps (initial gaps between
the faces, i.e. where the onsets fall within a step) the root mean square and the
largest error over them. Then the order fitted to |error| (or its rms) against the
mean step in contact and against dt_safety.

    python benchmarks/contact_energy.py [--cases headon offset three]
        [--safety 0.2 0.1 0.05 0.025 | --dt 0.12 0.06 ...] [--gaps 0.5 ...]

Cases (tests/test_energy.py has the same): headon (the issue's: u = 0.15 and
-0.10 m/s, v = 0.02 m/s, faces parallel), offset (the same with B raised by 0.6 of
a side: a 12 km contact off the line of centres, both floes spin), three (A at
0.15 m/s, B at rest, C at -0.10 m/s, B and C raised by 0.1 and 0.2 of a side: B is
struck, squeezed and struck again). docs/model.md §5 has the results.
"""

import argparse

import numpy as np

from pdem import config
from pdem.cases import energy_collision
from pdem.simulation import IterationInterval, Simulation

SIDE = 30e3
INTEGRATOR = ["verlet"]  # time.integrator of the runs (--integrator)
ELASTIC = ["contact.elastic=energy", "contact.energy_length=30", "contact.eta=0",
           "contact.mu=0", "contact.ridging=false", "drag.enabled=false", "drag.coriolis=false"]
T_END = {"headon": 8.0, "offset": 12.0, "three": 30.0}  # s: every contact over by then


def floes(kind, gap):
    """The case's floes (pdem.cases.energy_collision)."""
    return energy_collision(kind, gap, SIDE)


def kinetic(f):
    return 0.5 * (np.dot(f.mass, f.u**2 + f.v**2) + np.dot(f.inertia, f.omega**2))


def collide(kind, gap, dt_safety=None, dt=None):
    """(relative KE change, steps with a contact, their mean, smallest and largest step)."""
    items = [*ELASTIC, f"time.integrator={INTEGRATOR[0]}"]
    if dt_safety is not None:
        items.append(f"time.dt_safety={dt_safety}")
    if dt is not None:
        items.append(f"time.dt={dt}")
    sim = Simulation(floes(kind, gap), config.apply_overrides(config.Config(), items))
    e0 = kinetic(sim.floes)
    steps = []
    last = [sim.time]

    def watch(s):  # the step just taken: the time since the last call
        if s.contact_stats.n_contacts:
            steps.append(s.time - last[0])
        last[0] = s.time

    sim.add_callback(watch, IterationInterval(1))
    sim.run(T_END[kind], progress=False)
    if sim.contact_stats.n_contacts or not steps:
        raise RuntimeError(f"{kind}, gap {gap} m: the contacts did not end by {T_END[kind]} s")
    d = np.array(steps)
    return (kinetic(sim.floes) - e0) / e0, len(d), d.mean(), d.min(), d.max()


def order(x, err):
    """Least-squares slope of log |err| against log x."""
    return float(np.polyfit(np.log(x), np.log(np.abs(err)), 1)[0])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--cases", nargs="+", default=["headon", "offset", "three"])
    ap.add_argument("--safety", nargs="+", type=float, default=[0.2, 0.1, 0.05, 0.025])
    ap.add_argument("--dt", nargs="+", type=float, default=None, help="fixed steps instead")
    ap.add_argument("--gaps", nargs="+", type=float, default=[0.5], help="m")
    ap.add_argument("--integrator", default="verlet", choices=("verlet", "leapfrog"),
                    help="time.integrator (leapfrog: the bits of pdem <= 0.1)")
    a = ap.parse_args()
    INTEGRATOR[0] = a.integrator
    label = "dt" if a.dt else "dt_safety"
    for kind in a.cases:
        rows = []
        for s in (a.dt or a.safety):
            res = np.array([collide(kind, g, dt=s) if a.dt else collide(kind, g, dt_safety=s)
                            for g in a.gaps])
            err = res[:, 0]
            rms = float(np.sqrt(np.mean(err**2)))
            rows.append((s, rms, res[:, 2].mean()))
            one = len(a.gaps) == 1
            print(f"{kind:7s} {label} {s:<6g} steps {res[:, 1].mean():5.0f}  dt "
                  f"{res[:, 2].mean():.4f} ({res[:, 3].min():.4f}-{res[:, 4].max():.4f}) s  "
                  + (f"dKE/KE {err[0]:+.3e}" if one else
                     f"dKE/KE rms {rms:.3e}, largest {err[np.argmax(np.abs(err))]:+.3e}"),
                  flush=True)
        if len(rows) > 2:
            r = np.array(rows)
            print(f"{kind:7s} order vs mean dt {order(r[:, 2], r[:, 1]):.2f}"
                  + ("" if a.dt else f", vs dt_safety {order(r[:, 0], r[:, 1]):.2f}")
                  + f" (first three: {order(r[:3, 2], r[:3, 1]):.2f})", flush=True)


if __name__ == "__main__":
    main()
