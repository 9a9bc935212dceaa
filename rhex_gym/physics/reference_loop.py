"""The readable reference loop: the substeps of one stride of N robots through pymunk's public
API (``body.position``, ``body.force``, ``space.step``), ``dynamics.leg_step`` and
``dynamics.belly_force``, with each robot's ``RobotParams`` and ``Track``.

It is the tests' oracle: the stride kernel (``_stride.c``) does the same arithmetic in the same
order and must give the same trajectories bit for bit (``tests/test_kernel.py``). It is also
what runs where the kernel cannot be had (``kernel.choose``), about 60x slower.

It reads and writes the same arrays as the kernel (``StrideSim.leg``, ``.out``, ``.saved``
and the ``StridePlan``), so the two can be swapped between strides.
"""

from __future__ import annotations

from .dynamics import belly_force, leg_step
from .leg_state import foot_contact, store_contact


def run(sim, plan, i0: int, i1: int) -> int:
    """Substeps i0 <= i < i1 of the stride of ``sim`` (a ``StrideSim``); returns the substep at
    which the last robot's stride ended, or i1 (as ``rhex_run`` in ``_stride.c``). The robots
    that ended earlier are then still to be put back (``StrideSim.run_stride``)."""
    n, dt, every = sim.n, sim.params.dt, plan.every
    out, leg, saved, bodies = sim.out, sim.leg, sim.saved, sim.bodies
    active = out["active"]
    contacts = [[foot_contact(leg, j, r) for r in range(n)] for j in range(2)]

    def end_stride(r: int, i: int) -> None:
        out["n_done"][r] = i
        for k in range(3):
            b = bodies[k * n + r]
            saved[k, r] = (*b.position, *b.velocity)
            b.force = (0.0, 0.0)
        active[r] = False

    try:
        for i in range(i0, i1):
            for r in range(n):
                if not active[r]:
                    continue
                robot, track = sim.robots[r], sim.tracks.tracks[r]
                body, feet = bodies[r], (bodies[n + r], bodies[2 * n + r])
                pb, vb = body.position + body.velocity * dt, body.velocity
                if i == plan.n_sub[r]:  # the stride ends
                    end_stride(r, i)
                    continue
                if pb.y < sim.FALL_HEIGHT:  # the robot fell
                    out["fell"][r] = True
                    end_stride(r, i)
                    continue
                g = plan.gidx[r]
                legs = []
                try:
                    for j, foot in enumerate(feet):
                        pf = foot.position + foot.velocity * dt
                        legs.append((pf, leg_step(
                            tuple(pb), tuple(vb), tuple(pf), tuple(foot.velocity),
                            float(plan.ref_a[i, j, g]), float(plan.ref_s[i, j, g]),
                            contacts[j][r], lambda x, t=track: t.segment_at(x).contact_law(),
                            robot, dt)))
                except ZeroDivisionError:
                    out["diverged"][r] = True
                    end_stride(r, i)
                    continue
                energy, min_fy = float(out["energy"][r]), float(out["min_fy"][r])
                for j, (pf, o) in enumerate(legs):
                    if o.power > 0.0:
                        energy += o.power
                    if contacts[j][r].in_contact and pf.y < min_fy:
                        min_fy = pf.y
                    if o.foot_vx is not None:
                        feet[j].velocity = (o.foot_vx, feet[j].velocity.y)
                out["energy"][r], out["min_fy"][r] = energy, min_fy
                (_, o1), (_, o2) = legs
                fx, fy = o1.body_force[0] + o2.body_force[0], o1.body_force[1] + o2.body_force[1]
                if pb.y < robot.belly_height and track.penetrable_near(pb.x,
                                                                       robot.belly_half_length):
                    bfx, bfy = belly_force(pb.y, vb.x, vb.y, robot, dt)
                    if bfy > 0.0:
                        out["bellies"][r] += 1
                        fx, fy = fx + bfx, fy + bfy
                body.force = (fx, fy)
                feet[0].force, feet[1].force = o1.foot_force, o2.foot_force
                if contacts[0][r].slipping or contacts[1][r].slipping:
                    out["slips"][r] += 1
                if (i + 1) % every == 0:
                    plan.samples[(i + 1) // every - 1, :, r] = (o1.angle_error, o2.angle_error,
                                                                o1.torque, o2.torque)
            if not active.any():  # StrideSim puts back the robots that ended earlier
                return i
            sim.space.step(dt)
        return i1
    finally:
        for j in range(2):
            for r in range(n):
                store_contact(leg, j, r, contacts[j][r])
