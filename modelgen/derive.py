"""Equations of motion of a planar segment tree with sympy.physics.mechanics (Kane's method).

Everything that the kernels compute is derived here as sympy expressions in *plain* symbols named
as the generated C names them: coordinates (``hip_x``), speeds (``hip_x_rate``), parameters
(``m_thigh_r``) and inputs (``tau_hip_r``, ``heel_r_fx``). Parameters stay symbols: the C never
bakes a number in, so fitting and optimizing never regenerate code.
"""
from __future__ import annotations

from dataclasses import dataclass

import sympy as sm
import sympy.physics.mechanics as me

from .spec import ModelSpec


@dataclass(frozen=True)
class Quantity:
    """A named run-time quantity of the model: a state, parameter, input or output entry."""
    name: str
    unit: str
    description: str


@dataclass
class Derivation:
    spec: ModelSpec
    coordinates: list[sm.Symbol]
    speeds: list[sm.Symbol]
    states: list[Quantity]
    parameters: list[Quantity]
    parameter_defaults: list[tuple[str, float, str]]  # (name, multiplier, of) -> value = multiplier * of
    inputs: list[Quantity]
    mass_matrix: sm.Matrix  # M(q, p), NQ x NQ, symmetric positive definite
    forcing: sm.Matrix  # f(q, u, inputs, p): M u' = f
    contact_names: list[str]
    contact_position: sm.Matrix  # NC x 2: sphere centres in the ground frame
    contact_velocity: sm.Matrix  # NC x 2
    contact_angle: sm.Matrix  # NC: absolute angle of the segment carrying the contact
    contact_rate: sm.Matrix  # NC: its angular velocity
    contact_jacobian: sm.Matrix  # (NC*3) x NQ: rows x, y, rotation per contact; v = J u
    energy: sm.Matrix  # kinetic, potential (gravity; zero at y = 0)
    point_names: list[str]
    points: sm.Matrix  # NPOINTS x 2, functions of q and p only
    accelerations: list[sm.Symbol]  # a: the accelerations at which the residual's Jacobian is taken
    residual_jacobian: sm.Matrix  # NQ x NX: d(f - M a)/dx at fixed a and inputs (the integrator's Jacobian)
    input_jacobian: sm.Matrix  # NQ x NINPUT: df/d inputs (f is linear in them: the generalized-force map)
    kinematics_jacobian: sm.Matrix  # (NC*6) x NX: d(contact kinematics)/dx, rows in contact_kinematics' order
    points_jacobian: sm.Matrix  # (NPOINTS*2) x NQ: d(points)/dq, rows x, y per point


def jacobians(mass_matrix: sm.Matrix, forcing: sm.Matrix, kinematics: sm.Matrix, x: list, inputs: list,
              accelerations: list) -> tuple[sm.Matrix, sm.Matrix, sm.Matrix]:
    """The derivatives an implicit integrator needs, for an analytic Jacobian of u' = M^-1 f:
    du'/dx = M^-1 (d(f - M a)/dx + df/d inputs d inputs/dx) at a = u' (differentiate M u' = f).
    The residual f - M a is differentiated rather than M^-1 f: the inverse never appears
    symbolically, and the C solves with the M it has already factored."""
    residual = forcing - mass_matrix * sm.Matrix(accelerations)
    return residual.jacobian(x), forcing.jacobian(inputs), kinematics.jacobian(x)


def _sym(name: str) -> sm.Symbol:
    return sm.Symbol(name, real=True)


def derive(spec: ModelSpec) -> Derivation:
    t = me.dynamicsymbols._t
    coord_names = list(spec.coordinates)
    q_t = [sm.Function(n, real=True)(t) for n in coord_names]
    u_t = [sm.Function(n + "_rate", real=True)(t) for n in coord_names]
    qi = dict(zip(coord_names, q_t))
    ui = dict(zip(coord_names, u_t))

    g = _sym("g")
    parameters = [Quantity("g", "m/s^2", "gravitational acceleration")]
    defaults: list[tuple[str, float, str]] = [("g", spec.gravity_m_s2, "1")]
    inputs: list[Quantity] = []

    N = me.ReferenceFrame("N")
    ground = me.Point("ground")
    ground.set_vel(N, 0)

    frames: dict[str, me.ReferenceFrame] = {}
    origins: dict[str, me.Point] = {}
    lengths: dict[str, sm.Symbol] = {}
    bodies = []
    loads = []
    potential = sm.S.Zero
    points: list[tuple[str, me.Point]] = []
    contacts: list[tuple[str, me.Point, str]] = []  # name, sphere centre, carrying segment
    mass_total = sm.S.Zero
    com_sum = 0 * N.x

    for seg in spec.segments:
        s = seg.name
        m, l, inertia = _sym(f"m_{s}"), _sym(f"l_{s}"), _sym(f"I_{s}")
        cx, cy = _sym(f"com_x_{s}"), _sym(f"com_y_{s}")
        lengths[s] = l
        parameters += [
            Quantity(m.name, "kg", f"mass of {s}"),
            Quantity(l.name, "m", f"length of {s}"),
            Quantity(inertia.name, "kg m^2", f"moment of inertia of {s} about its COM"),
            Quantity(cx.name, "m", f"COM of {s}, x in its frame"),
            Quantity(cy.name, "m", f"COM of {s}, y in its frame"),
        ]
        defaults += [
            (m.name, seg.mass_fraction, "body_mass"),
            (l.name, seg.length_fraction, "height"),
            (inertia.name, seg.mass_fraction * (seg.gyration_fraction * seg.length_fraction) ** 2,
             "body_mass*height^2"),
            (cx.name, seg.com[0] * seg.length_fraction, "height"),
            (cy.name, seg.com[1] * seg.length_fraction, "height"),
        ]
        if seg.is_base:
            x, y, pitch = (qi[c] for c in seg.coordinates)
            ux, uy, upitch = (ui[c] for c in seg.coordinates)
            frame = N.orientnew(f"{s}_frame", "Axis", (pitch, N.z))
            frame.set_ang_vel(N, upitch * N.z)
            origin = ground.locatenew(f"{s}_origin", x * N.x + y * N.y)
            origin.set_vel(N, ux * N.x + uy * N.y)
            points.append(("hip", origin))
            top = origin.locatenew("shoulder", l * frame.y)
            top.v2pt_theory(origin, N, frame)
            points.append(("shoulder", top))
        else:
            (c,) = seg.coordinates
            parent_frame, parent_origin = frames[seg.parent], origins[seg.parent]
            frame = parent_frame.orientnew(f"{s}_frame", "Axis", (qi[c], N.z))
            frame.set_ang_vel(parent_frame, ui[c] * N.z)
            if seg.attach == "point":  # a joint anywhere on the parent, e.g. the toes' MTP joint
                jx, jy = _sym(f"joint_x_{s}"), _sym(f"joint_y_{s}")
                parent_length = spec.segment(seg.parent).length_fraction
                parameters += [Quantity(jx.name, "m", f"{c} joint, x in the {seg.parent} frame"),
                               Quantity(jy.name, "m", f"{c} joint, y in the {seg.parent} frame")]
                defaults += [(jx.name, seg.joint_position[0] * parent_length, "height"),
                             (jy.name, seg.joint_position[1] * parent_length, "height")]
                offset = jx * parent_frame.x + jy * parent_frame.y
            else:
                offset = 0 if seg.attach == "origin" else -lengths[seg.parent] * parent_frame.y
            origin = parent_origin.locatenew(f"{s}_origin", offset)
            origin.v2pt_theory(parent_origin, N, parent_frame)
            if seg.attach != "origin":
                points.append((c, origin))  # the joint centre, named after its angle
            if c in spec.joint_torques:
                tau = _sym(f"tau_{c}")
                inputs.append(Quantity(tau.name, "N m", f"{c} joint torque on {s} (+ccw), reaction on {seg.parent}"))
                loads += [(frame, tau * N.z), (parent_frame, -tau * N.z)]
        frames[s], origins[s] = frame, origin
        com = origin.locatenew(f"{s}_com", cx * frame.x + cy * frame.y)
        com.v2pt_theory(origin, N, frame)
        bodies.append(me.RigidBody(s, com, frame, m, (me.inertia(frame, 0, 0, inertia), com)))
        loads.append((com, -m * g * N.y))
        if s in spec.external_forces:  # a push or a pull on the segment (push-recovery studies)
            ex, ey = _sym(f"ext_{s}_fx"), _sym(f"ext_{s}_fy")
            inputs += [Quantity(ex.name, "N", f"external force on {s}, x, applied at its centre of mass"),
                       Quantity(ey.name, "N", f"external force on {s}, y, applied at its centre of mass")]
            loads.append((com, ex * N.x + ey * N.y))
        potential += m * g * com.pos_from(ground).dot(N.y)
        mass_total += m
        com_sum += m * com.pos_from(ground)

        for con in seg.contacts:
            px, py, radius = _sym(f"{con.name}_x"), _sym(f"{con.name}_y"), _sym(f"{con.name}_radius")
            parameters += [
                Quantity(px.name, "m", f"{con.name} sphere centre, x in the {s} frame"),
                Quantity(py.name, "m", f"{con.name} sphere centre, y in the {s} frame"),
                Quantity(radius.name, "m", f"{con.name} sphere radius (used by the contact laws)"),
            ]
            defaults += [
                (px.name, con.position[0] * seg.length_fraction, "height"),
                (py.name, con.position[1] * seg.length_fraction, "height"),
                (radius.name, con.radius * seg.length_fraction, "height"),
            ]
            centre = origin.locatenew(con.name, px * frame.x + py * frame.y)
            centre.v2pt_theory(origin, N, frame)
            points.append((con.name, centre))
            contacts.append((con.name, centre, s))
            fx, fy, mz = _sym(f"{con.name}_fx"), _sym(f"{con.name}_fy"), _sym(f"{con.name}_mz")
            inputs += [
                Quantity(fx.name, "N", f"ground force on {con.name}, x, applied at the sphere centre"),
                Quantity(fy.name, "N", f"ground force on {con.name}, y, applied at the sphere centre"),
                Quantity(mz.name, "N m", f"ground moment on {s} from {con.name} (+ccw)"),
            ]
            loads += [(centre, fx * N.x + fy * N.y), (frame, mz * N.z)]

    kane = me.KanesMethod(N, q_ind=q_t, u_ind=u_t,
                          kd_eqs=[q.diff(t) - u for q, u in zip(q_t, u_t)])
    kane.kanes_equations(bodies, loads)

    plain = {f: _sym(n) for f, n in zip(q_t, coord_names)}
    plain.update({f: _sym(n + "_rate") for f, n in zip(u_t, coord_names)})

    def to_plain(expr):
        return sm.sympify(expr).xreplace(plain)

    mass_matrix = kane.mass_matrix.xreplace(plain)
    forcing = kane.forcing.xreplace(plain)

    kinetic = sum(b.kinetic_energy(N) for b in bodies)
    com_body = com_sum / mass_total
    points.append(("com", None))

    pos, vel, ang, rate, jac = [], [], [], [], []
    for _, centre, segment in contacts:
        r = centre.pos_from(ground)
        v = centre.vel(N)
        pos.append([to_plain(r.dot(N.x)), to_plain(r.dot(N.y))])
        vel.append([to_plain(v.dot(N.x)), to_plain(v.dot(N.y))])
        w = frames[segment].ang_vel_in(N).dot(N.z)
        ang.append(to_plain(sum(qi[c] for c in _chain(spec, segment))))
        rate.append(to_plain(w))
        for comp in (v.dot(N.x), v.dot(N.y), w):
            jac.append([to_plain(sm.expand(comp).coeff(u)) for u in u_t])

    point_xy = []
    for _, p in points:
        r = com_body if p is None else p.pos_from(ground)
        point_xy.append([to_plain(r.dot(N.x)), to_plain(r.dot(N.y))])

    accelerations = [_sym(n + "_accel") for n in coord_names]
    kinematics = sm.Matrix([[pos[c][0], pos[c][1], vel[c][0], vel[c][1], ang[c], rate[c]] for c in range(len(contacts))])
    x_plain = [_sym(n) for n in coord_names] + [_sym(n + "_rate") for n in coord_names]
    residual_jac, input_jac, kin_jac = jacobians(
        mass_matrix, forcing, kinematics.reshape(kinematics.shape[0] * kinematics.shape[1], 1) if contacts
        else sm.zeros(0, 1), x_plain, [_sym(i.name) for i in inputs], accelerations)
    states = ([Quantity(n, "m" if i < 2 else "rad", f"{n} coordinate") for i, n in enumerate(coord_names)]
              + [Quantity(n + "_rate", "m/s" if i < 2 else "rad/s", f"time derivative of {n}")
                 for i, n in enumerate(coord_names)])
    return Derivation(
        spec=spec,
        coordinates=[_sym(n) for n in coord_names],
        speeds=[_sym(n + "_rate") for n in coord_names],
        states=states,
        parameters=parameters,
        parameter_defaults=defaults,
        inputs=inputs,
        mass_matrix=mass_matrix,
        forcing=forcing,
        contact_names=[c[0] for c in contacts],
        contact_position=sm.Matrix(pos),
        contact_velocity=sm.Matrix(vel),
        contact_angle=sm.Matrix(ang),
        contact_rate=sm.Matrix(rate),
        contact_jacobian=sm.Matrix(jac),
        energy=sm.Matrix([to_plain(kinetic), to_plain(potential)]),
        point_names=[n for n, _ in points],
        points=sm.Matrix(point_xy),
        accelerations=accelerations,
        residual_jacobian=residual_jac,
        input_jacobian=input_jac,
        kinematics_jacobian=kin_jac,
        points_jacobian=sm.Matrix(point_xy).reshape(2 * len(point_xy), 1).jacobian(x_plain[:len(coord_names)]),
    )


def _chain(spec: ModelSpec, segment: str) -> list[str]:
    """Rotational coordinates from the base to `segment`: their sum is its absolute angle."""
    seg = spec.segment(segment)
    if seg.is_base:
        return [seg.coordinates[2]]
    return _chain(spec, seg.parent) + [seg.coordinates[0]]
