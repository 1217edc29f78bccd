"""Named containers of the arrays the kernels take: numba structrefs.

A structref reaches a kernel as one pointer, so a call costs no more than with loose arrays.
The same containers as typing.NamedTuples cost 2 to 3 us more per call from Python (numba
unboxes every field on every call, slower than loose arguments): some 15 % of a record
interval (11 steps, two calls) of the paper's net without contact.

From Python a container is opaque: whoever builds one keeps its arrays, which the kernels
read and write in place. Each container is built by a cached jit constructor, so a new
process loads it from numba's cache like any kernel.
"""
from __future__ import annotations

import numpy as np
from numba import njit
from numba.core import types
from numba.experimental import structref


def _define(proxy: type, typeclass: type, fields: tuple[str, ...]) -> None:
    structref.define_constructor(proxy, typeclass, fields)
    structref.define_boxing(typeclass, proxy)


@structref.register
class NetType(types.StructRef):
    """The numba type of Net."""

    pass


class Net(structref.StructRefProxy):
    """The frozen arrays of a net (n nodes, e elements)."""

    def __new__(cls, mass, inv_mass, elem_i, elem_j, rest_length, stiffness, damping,
                segment_reduced_mass, elem_radius, node_radius, gravity, unfold_force_n,
                unfold_dt_s, segment_elements):
        """mass, inv_mass (n,) kg, 1/kg; elem_i, elem_j (e,) end nodes (stored unsigned:
        numba then skips the negative-index wraparound on every gather); rest_length (e,) m;
        stiffness (e,) N/m; damping (e,) N s/m; segment_reduced_mass (e,) kg, that of the end
        nodes of each element's tether segment at subdivisions 1; elem_radius (e,),
        node_radius (n,) m, tether radii for contact; gravity (3,) m/s^2; unfold_force_n N,
        the Coulomb resistance of a folded segment, and unfold_dt_s s, the time scale of its
        rate-limited branch; segment_elements, the elements of every segment (consecutive)."""
        def f64(a):
            return np.ascontiguousarray(a, np.float64)

        def end(a):
            return np.ascontiguousarray(a, np.uint64)

        return _new_net(f64(mass), f64(inv_mass), end(elem_i), end(elem_j), f64(rest_length),
                        f64(stiffness), f64(damping), f64(segment_reduced_mass),
                        f64(elem_radius), f64(node_radius), f64(gravity), float(unfold_force_n),
                        float(unfold_dt_s), int(segment_elements))


_define(Net, NetType, ('mass', 'inv_mass', 'elem_i', 'elem_j', 'rest_length', 'stiffness',
                       'damping', 'segment_reduced_mass', 'elem_radius', 'node_radius',
                       'gravity', 'unfold_force_n', 'unfold_dt_s', 'segment_elements'))


@njit(cache=True)
def _new_net(*fields):
    return Net(*fields)


@structref.register
class NetStateType(types.StructRef):
    """The numba type of NetState."""

    pass


class NetState(structref.StructRefProxy):
    """The evolving arrays of a net, written in place by the kernels."""

    def __new__(cls, x, v, force, tension, folded):
        """X (n, 3) m; v (n, 3) m/s, at the half step; force (n, 3) N, zero between steps;
        tension (e,) N, of the last step; folded (e,) bool, its segment never yet pulled out."""
        return _new_net_state(x, v, force, tension, folded)


_define(NetState, NetStateType, ('x', 'v', 'force', 'tension', 'folded'))


@njit(cache=True)
def _new_net_state(*fields):
    return NetState(*fields)


@structref.register
class ContactStateType(types.StructRef):
    """The numba type of ContactState."""

    pass


class ContactState(structref.StructRefProxy):
    """Self-contact: the Verlet candidate list, its reference frame and the statistics."""

    def __new__(cls, pairs, gaps, x_build, x_prev, frame, frame_elapsed_s, budget, moved,
                step, bounds, friction, skin_m, horizon_s, stats, scheme=0, listed=None):
        """Pairs (k, 2) int64 candidate elements and gaps (k,) m lower bounds on their
        surface gaps (the kernels replace both on a rebuild and update the bounds at every
        step); x_build (n, 3) m, positions at that build; x_prev (n, 3) m, at the last
        step's self-contact; frame (contact.N_FRAME,) and frame_elapsed_s s, the reference frame of
        the build (a rigid motion: velocity m/s, angular velocity rad/s, origin m); budget
        (n,) m, each node's inflation; moved (n,) m, its displacement in that frame; step
        (n,) m, a bound on its displacement in this step; bounds (contact.N_BOUNDS,), the
        reach factor and the spin reach (m); friction,
        Coulomb coefficient; skin_m m and horizon_s s of the budget; stats (N_STATS,)
        accumulated counters (contact.S_*); scheme, the narrow phase and relaxation
        (contact_fast.SCHEMES: 0 reference, 1 fast); listed (e,) bool, the elements the list
        holds (live at its build or added since; sized by the first build if empty)."""
        listed = np.zeros(0, np.bool_) if listed is None else listed
        return _new_contact_state(pairs, gaps, x_build, x_prev, frame, float(frame_elapsed_s),
                                  budget, moved, step, bounds, float(friction),
                                  float(skin_m), float(horizon_s), stats, int(scheme), listed)


_define(ContactState, ContactStateType, (
    'pairs', 'gaps', 'x_build', 'x_prev', 'frame', 'frame_elapsed_s', 'budget', 'moved', 'step',
    'bounds', 'friction', 'skin_m', 'horizon_s', 'stats', 'scheme', 'listed'))


@njit(cache=True)
def _new_contact_state(*fields):
    return ContactState(*fields)


@structref.register
class TargetType(types.StructRef):
    """The numba type of Target."""

    pass


class Target(structref.StructRefProxy):
    """The rigid target: its state as views into one array, its parameters, boxes, events,
    and the bounds its contact kernel carries from step to step."""

    def __new__(cls, position, velocity, quaternion, angular_momentum, params, boxes,
                events, cull=None):
        """Position (3,) m, velocity (3,) m/s, quaternion (4,), angular_momentum (3,)
        kg m^2/s: views into one state array (target.target_state); params (N_TPARAMS,),
        boxes (nb, N_BOX), events (N_EVENTS,): the layouts of target.py; cull, a
        TargetCull (a new, empty one by default: the kernel sizes it)."""
        return _new_target(position, velocity, quaternion, angular_momentum, params, boxes,
                           events, TargetCull() if cull is None else cull)


_define(Target, TargetType, ('position', 'velocity', 'quaternion', 'angular_momentum',
                             'params', 'boxes', 'events', 'cull'))


@njit(cache=True)
def _new_target(*fields):
    return Target(*fields)


@structref.register
class TargetCullType(types.StructRef):
    """The numba type of TargetCull."""

    pass


class TargetCull(structref.StructRefProxy):
    """What target.target_contact carries from step to step to skip the far nodes and
    segments; written (and sized, allocated on first use) by that kernel only."""

    def __new__(cls):
        """Empty: node_keys (nb, n) and elem_keys (nb, e) m, per box a lower bound on each
        node's distance to it and each element's to its edges, plus the drift then; x_prev
        (n, 3) m and pose_prev (12,) (centre, rotation matrix) at the last step; boxes_prev
        (nb, N_BOX) the boxes then; local (n, 3) m scratch box-frame positions, stamp (n,)
        the box pass that wrote each; book (target.N_BOOK,): drift, validity, pass count."""
        def empty(*shape):
            return np.zeros(shape)

        return _new_target_cull(empty(0, 0), empty(0, 0), empty(0, 3), empty(12),
                                empty(0, 0), empty(0, 3), empty(0), empty(0))


_define(TargetCull, TargetCullType, ('node_keys', 'elem_keys', 'x_prev', 'pose_prev',
                                     'boxes_prev', 'local', 'stamp', 'book'))


@njit(cache=True)
def _new_target_cull(*fields):
    return TargetCull(*fields)


@structref.register
class RigType(types.StructRef):
    """The numba type of Rig."""

    pass


class Rig(structref.StructRefProxy):
    """The closing line, the main tether and the chaser (physics/rigging.py builds them)."""

    def __new__(cls, line_on, path, is_winch, line_params, line_state, seg_len, seg_dir, ratio,
                seg_tension, tether_on, bridle, chaser, attach_body, tether_state,
                tether_params, wrench, tether2_on=False, bridle2=None, attach_body2=None,
                tether2_state=None, tether2_params=None):
        """line_on: a closing line; path (m,) int64 node indices of its loop, is_winch (m,)
        bool, line_params (rigging.N_LINE_PARAMS,), line_state (rigging.N_LINE_STATE,);
        seg_len (m,), seg_dir (m, 3), ratio (m,), seg_tension (m,) its per-segment scratch.
        tether_on: a main tether; bridle (k,) int64 nodes sharing its pull; chaser (Target)
        the chaser's rigid body; attach_body (3,) m the spool point in the chaser's frame;
        tether_state (tether.N_TETHER_STATE,), tether_params (tether.N_TETHER_PARAMS,);
        wrench (tether.N_WRENCH,): the chaser's external force and torque. tether2_on: a
        second main tether (tether.attachments 2), its bridle2, attach_body2, tether2_state
        and tether2_params as the first's (copies of the first's arrays when off, unused)."""
        if not tether2_on:
            bridle2, attach_body2 = bridle, attach_body
            tether2_state, tether2_params = tether_state.copy(), tether_params.copy()
        return _new_rig(bool(line_on), path, is_winch, line_params, line_state, seg_len,
                        seg_dir, ratio, seg_tension, bool(tether_on), bridle, chaser,
                        attach_body, tether_state, tether_params, wrench, bool(tether2_on),
                        bridle2, attach_body2, tether2_state, tether2_params)


_define(Rig, RigType, ('line_on', 'path', 'is_winch', 'line_params', 'line_state', 'seg_len',
                       'seg_dir', 'ratio', 'seg_tension', 'tether_on', 'bridle', 'chaser',
                       'attach_body', 'tether_state', 'tether_params', 'wrench', 'tether2_on',
                       'bridle2', 'attach_body2', 'tether2_state', 'tether2_params'))


@njit(cache=True)
def _new_rig(*fields):
    return Rig(*fields)
