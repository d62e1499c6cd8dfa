"""Compiled finger blocking of a live (glove-driven) hand, for primitive obstacles.

``prehension.server.live.fingers.blocked_fingers`` moves each finger toward the glove's flexion only
as far as its sensors stay out of everything: 9 fractions of the move, then 9 between
the last free and the first blocked one. In numpy that costs ~0.1–0.25 ms a frame
(dispatch over a few hundred points); this kernel does the same search per finger with
only that finger's joint chain recomputed per trial, stopping at the first blocked
fraction, in ~10 µs. Same formulas as ``hand_kernel.sensor_centres`` (Rodrigues per
joint), ``primitive_kernel.query`` (world → local, then the shape's local distance) and
the numpy sphere–sphere gap, in the same order, so the postures equal the numpy path's
exactly (tests/server/live/test_fingers.py checks against the finger-by-finger
reference). Obstacles that are not primitives (meshes, composites) keep the numpy path.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from prehension.server.kernels import fk as fk_kernel

from prehension.server.kernels import ik as ik_kernel
from prehension.server.kernels.glove import glove_goal
from prehension.server.kernels.hand import place_joint, place_sensor
from prehension.server.kernels.primitives import _local

DEG = np.pi / 180.0


@njit(cache=True)
def _group_centres(parent, offsets, axes, dof, sensor_joint, sensor_offset, wrist_R, wrist_p,
                   q_deg, chain, own, R, P, out):
    """Centres (len(own), 3) of the sensors ``own`` for posture ``q_deg`` (n,) degrees,
    computing only the subtree joints in ``chain`` (ascending: parents first), with
    ``hand_kernel``'s joint and sensor placement."""
    for c in range(chain.shape[0]):
        j = chain[c]
        pj = parent[j]
        t = q_deg[dof[j]] * DEG if dof[j] >= 0 else 0.0
        if pj < 0:
            place_joint(j, wrist_R, wrist_p, offsets, axes, dof[j] >= 0, t, R, P)
        else:
            place_joint(j, R[pj], P[pj], offsets, axes, dof[j] >= 0, t, R, P)
    for k in range(own.shape[0]):
        i = own[k]
        sj = sensor_joint[i]
        if sj < 0:
            place_sensor(i, wrist_R, wrist_p, sensor_offset, out, k)
        else:
            place_sensor(i, R[sj], P[sj], sensor_offset, out, k)


@njit(cache=True)
def _primitive_distance(kind, prm, pose, wx, wy, wz, res):
    """Signed distance of the world point (wx, wy, wz) to a primitive at ``pose``, as
    ``primitive_kernel.query`` computes it (world → local, then the local query)."""
    px, py, pz = wx - pose[0, 3], wy - pose[1, 3], wz - pose[2, 3]
    x = px * pose[0, 0] + py * pose[1, 0] + pz * pose[2, 0]
    y = px * pose[0, 1] + py * pose[1, 1] + pz * pose[2, 1]
    z = px * pose[0, 2] + py * pose[1, 2] + pz * pose[2, 2]
    _local(kind, prm, x, y, z, res)
    return res[0]


@njit(cache=True)
def _clear(centres, radius, own, kinds, params, poses, spheres, tol, res):
    """True when every sensor of ``own`` (centres (len(own), 3)) keeps at least -tol of
    gap to every primitive obstacle and static sphere."""
    for i in range(own.shape[0]):
        r_i = radius[own[i]]
        wx, wy, wz = centres[i, 0], centres[i, 1], centres[i, 2]
        for k in range(kinds.shape[0]):
            if not _primitive_distance(kinds[k], params[k], poses[k], wx, wy, wz, res) - r_i >= -tol:
                return False
        for k in range(spheres.shape[0]):
            dx, dy, dz = wx - spheres[k, 0], wy - spheres[k, 1], wz - spheres[k, 2]
            if not np.sqrt(dx * dx + dy * dy + dz * dz) - r_i - spheres[k, 3] >= -tol:
                return False
    return True


@njit(cache=True)
def block_groups(parent, offsets, axes, dof, sensor_joint, sensor_offset, sensor_radius, wrist_R, wrist_p,
                 q0, q_goal, g_dofs, g_dofs_ptr, g_own, g_own_ptr, g_chain, g_chain_ptr,
                 kinds, params, poses, spheres, tol, fractions):
    """Move each group (a finger, the thumb, the palm) from ``q0`` toward ``q_goal``
    (n,) degrees as far as it stays free. Returns (q (n,), fractions (G,)): 1 = the
    whole move (q takes q_goal's values exactly), 0 = none (already inside at the
    start, or nothing to move: every DOF within np.allclose of its goal). Groups are
    CSR lists: DOF indices, own sensor indices (into the hand's sensors) and the
    subtree joints that carry them.

    The search is the numpy path's: the first blocked one of ``fractions``, then
    ``fractions`` again between the last free and the first blocked one, keeping the
    last free; a sub-search with nothing free keeps the lower bound."""
    G = g_dofs_ptr.shape[0] - 1
    best = np.zeros(G)
    q = q0.copy()
    moving = np.zeros(G, np.bool_)
    for g in range(G):
        for d in g_dofs[g_dofs_ptr[g]:g_dofs_ptr[g + 1]]:
            if not abs(q0[d] - q_goal[d]) <= 1e-8 + 1e-5 * abs(q_goal[d]):  # np.allclose, per DOF
                moving[g] = True
    h = parent.shape[0]
    R = np.empty((h, 3, 3))
    P = np.empty((h, 3))
    trial = q0.copy()
    res = np.empty(7)
    nf = fractions.shape[0]
    for g in range(G):
        if not moving[g]:
            continue
        dofs = g_dofs[g_dofs_ptr[g]:g_dofs_ptr[g + 1]]
        own = g_own[g_own_ptr[g]:g_own_ptr[g + 1]]
        chain = g_chain[g_chain_ptr[g]:g_chain_ptr[g + 1]]
        centres = np.empty((own.shape[0], 3))
        first_blocked = -1
        for k in range(nf):
            f = fractions[k]
            for d in dofs:
                trial[d] = q0[d] + f * (q_goal[d] - q0[d])
            _group_centres(parent, offsets, axes, dof, sensor_joint, sensor_offset, wrist_R, wrist_p,
                           trial, chain, own, R, P, centres)
            if not _clear(centres, sensor_radius, own, kinds, params, poses, spheres, tol, res):
                first_blocked = k
                break
        if first_blocked < 0:
            best[g] = 1.0
        elif first_blocked > 0:
            lo, hi = fractions[first_blocked - 1], fractions[first_blocked]
            chosen = lo
            for k in range(nf):
                f = lo + (hi - lo) * fractions[k]
                for d in dofs:
                    trial[d] = q0[d] + f * (q_goal[d] - q0[d])
                _group_centres(parent, offsets, axes, dof, sensor_joint, sensor_offset, wrist_R, wrist_p,
                               trial, chain, own, R, P, centres)
                if _clear(centres, sensor_radius, own, kinds, params, poses, spheres, tol, res):
                    chosen = f
            best[g] = chosen
        for d in dofs:  # the next group starts from q0 again
            trial[d] = q0[d]
            if best[g] == 1.0:
                q[d] = q_goal[d]
            elif best[g] > 0.0:
                q[d] = q0[d] + best[g] * (q_goal[d] - q0[d])
    return q, best


@njit(cache=True)
def sensor_gaps(centres, radii, kinds, params, poses, spheres):
    """(k,) smallest gap (metres) of each sphere (centres (k, 3), radii (k,)) to any
    primitive obstacle or static sphere; +inf when there is none."""
    n = centres.shape[0]
    out = np.full(n, np.inf)
    res = np.empty(7)
    for i in range(n):
        wx, wy, wz = centres[i, 0], centres[i, 1], centres[i, 2]
        g = np.inf
        for k in range(kinds.shape[0]):
            g = min(g, _primitive_distance(kinds[k], params[k], poses[k], wx, wy, wz, res) - radii[i])
        for k in range(spheres.shape[0]):
            dx, dy, dz = wx - spheres[k, 0], wy - spheres[k, 1], wz - spheres[k, 2]
            g = min(g, np.sqrt(dx * dx + dy * dy + dz * dz) - radii[i] - spheres[k, 3])
        out[i] = g
    return out


@njit(cache=True)
def _gap(hc, x, y, z):
    """Distance of a point to the nearest of the hand centres hc (H, 3)."""
    best = np.inf
    for h in range(hc.shape[0]):
        dx, dy, dz = x - hc[h, 0], y - hc[h, 1], z - hc[h, 2]
        best = min(best, np.sqrt(dx * dx + dy * dy + dz * dz))
    return best


@njit(cache=True)
def gather_near(hc, own, reach_cap, margin, obj_kinds, obj_params, obj_poses, obj_bounds, obj_use,
                act_bounds, vol_use, vol_kinds, vol_params, vol_poses, vol_bounds, spheres, sph_use):
    """What hands with centres ``hc`` (H, 3) could touch (server/live/world.py's pack).

    The reach is the hands' own extent now (``own`` (k, 4) their sensor spheres: the
    farthest sensor surface from its nearest hand centre) plus ``margin``, at most
    ``reach_cap`` (metres). Kept: objects with ``obj_use`` whose bounding sphere
    (``obj_bounds`` (K, 4) centre, radius) comes within reach; per actor a whose
    bounding sphere ``act_bounds[a]`` does, its volumes with ``vol_use[a, v]`` whose
    bounding sphere does and its sensors with ``sph_use[a, s]`` whose surface does.
    Returns (kinds, params, poses) of the kept obstacles (objects first, then each
    actor's volumes), their sources (k, 2) (-1, object row) or (actor, volume), the kept
    sphere sensors (s, 4) and their sources (s, 2) (actor, sensor)."""
    extent = 0.0
    for i in range(own.shape[0]):
        extent = max(extent, _gap(hc, own[i, 0], own[i, 1], own[i, 2]) + own[i, 3])
    reach = min(reach_cap, extent + margin)
    K = obj_kinds.shape[0]
    A, V = vol_kinds.shape[0], vol_kinds.shape[1]
    m = spheres.shape[1]
    o_src = np.empty((K + A * V, 2), np.int64)
    s_src = np.empty((A * m, 2), np.int64)
    n_o = 0
    n_s = 0
    for i in range(K):
        if obj_use[i] and _gap(hc, obj_bounds[i, 0], obj_bounds[i, 1], obj_bounds[i, 2]) < reach + obj_bounds[i, 3]:
            o_src[n_o, 0], o_src[n_o, 1] = -1, i
            n_o += 1
    for a in range(A):
        if not _gap(hc, act_bounds[a, 0], act_bounds[a, 1], act_bounds[a, 2]) < reach + act_bounds[a, 3]:
            continue
        for v in range(V):
            if vol_use[a, v] and _gap(hc, vol_bounds[a, v, 0], vol_bounds[a, v, 1], vol_bounds[a, v, 2]) \
                    < reach + vol_bounds[a, v, 3]:
                o_src[n_o, 0], o_src[n_o, 1] = a, v
                n_o += 1
        for s in range(m):
            if sph_use[a, s] and _gap(hc, spheres[a, s, 0], spheres[a, s, 1], spheres[a, s, 2]) \
                    - spheres[a, s, 3] < reach:
                s_src[n_s, 0], s_src[n_s, 1] = a, s
                n_s += 1
    kinds = np.empty(n_o, np.int64)
    params = np.empty((n_o, 4))
    poses = np.empty((n_o, 4, 4))
    for j in range(n_o):
        a, i = o_src[j, 0], o_src[j, 1]
        if a < 0:
            kinds[j] = obj_kinds[i]
            params[j] = obj_params[i]
            poses[j] = obj_poses[i]
        else:
            kinds[j] = vol_kinds[a, i]
            params[j] = vol_params[a, i]
            poses[j] = vol_poses[a, i]
    near_spheres = np.empty((n_s, 4))
    for j in range(n_s):
        near_spheres[j] = spheres[s_src[j, 0], s_src[j, 1]]
    return kinds, params, poses, o_src[:n_o].copy(), near_spheres, s_src[:n_s].copy()


@njit(cache=True)
def live_step(
        # the arm: ik_kernel.solve_one's chain and parameters, the target in the body frame
        c_dofs, c_offsets, c_axes, c_tool_off, c_tool_rot, c_lower, c_upper, c_natural, target,
        ik_weight, ik_max_iterations, ik_null_gain, ik_damping, ik_max_step, ik_pos_tol, ik_ori_tol,
        # the actor: fk_kernel._state's tables, posture (degrees), base, the hand-center joint
        j_parent, j_rotation, j_skew, j_skew2, j_offsets, j_dof, base_R, base_p,
        s_joint, s_offset, s_radius, v_joint, v_local, v_centre, v_radius, q, hc_joint,
        # the fingers: hand kinematics, groups, the goal posture; ``fingers`` False = arm only
        fingers, h_wrist, h_parent, h_offsets, h_axes, h_dof, h_sensor_joint, h_sensor_offset, h_sensor_radius,
        g_dofs, g_dofs_ptr, g_own, g_own_ptr, g_chain, g_chain_ptr, q_goal, side_sensors, touch_sensors,
        # the world (server/live/world.py's pack, with this call's use masks)
        reach_cap, margin, obj_kinds, obj_params, obj_poses, obj_bounds, obj_use, act_bounds, vol_use,
        vol_kinds, vol_params, vol_poses, vol_bounds, spheres, sph_use, tol, fractions, touch_distance):
    """One live glove frame of one hand, compiled end to end: the arm's warm-started IK
    (``ik_kernel.solve_one``, as ``ArmIK.track``), the actor's state, what is near the
    hand (:func:`gather_near`), the finger search (:func:`block_groups`), the state again
    and the touching sensors (:func:`sensor_gaps`). The same functions the Python path
    calls one by one, so the same answers.

    Returns (q, ik (position error m, orientation error rad, iterations, reason), state
    (rot, pos, spheres, volume poses, volume spheres, bound), touching (len(touch_sensors),)
    bool, stage). ``stage`` 2: done; 1: the arm moved and the state is its, but an
    obstacle near the hand is not a primitive (kinds, o_src, near spheres follow in
    ``near``) and the caller finishes the fingers in Python; 0: ``fingers`` was False."""
    deg = np.pi / 180.0
    n_arm = c_dofs.shape[0]
    theta0 = np.empty(n_arm)
    for k in range(n_arm):
        theta0[k] = q[c_dofs[k]] * deg
    theta, pe, oe, its, reason = ik_kernel.solve_one(c_offsets, c_axes, c_tool_off, c_tool_rot, c_lower, c_upper,
                                                     c_natural, target, theta0, ik_weight, ik_max_iterations,
                                                     ik_null_gain, ik_damping, ik_max_step, ik_pos_tol, ik_ori_tol)
    q = q.copy()
    for k in range(n_arm):
        q[c_dofs[k]] = theta[k] * (180.0 / np.pi)
    ik = (pe, oe, its, reason)
    state = fk_kernel._state(j_parent, j_rotation, j_skew, j_skew2, j_offsets, j_dof, q * deg, base_R, base_p,
                             s_joint, s_offset, s_radius, v_joint, v_local, v_centre, v_radius)
    touching = np.zeros(touch_sensors.shape[0], np.bool_)
    empty = (np.zeros(0, np.int64), np.zeros((0, 4)), np.zeros((0, 4, 4)), np.zeros((0, 2), np.int64),
             np.zeros((0, 4)), np.zeros((0, 2), np.int64))
    if not fingers:
        return q, ik, state, touching, 0, empty
    rot, pos, sph = state[0], state[1], state[2]
    hc = pos[hc_joint:hc_joint + 1].copy()
    own = np.empty((side_sensors.shape[0], 4))
    for i in range(side_sensors.shape[0]):
        own[i] = sph[side_sensors[i]]
    near = gather_near(hc, own, reach_cap, margin, obj_kinds, obj_params, obj_poses, obj_bounds, obj_use,
                       act_bounds, vol_use, vol_kinds, vol_params, vol_poses, vol_bounds, spheres, sph_use)
    kinds, params, poses = near[0], near[1], near[2]
    for k in range(kinds.shape[0]):
        if kinds[k] < 0:
            return q, ik, state, touching, 1, near
    wrist_R = rot[h_wrist].copy()
    wrist_p = pos[h_wrist].copy()
    q2, _ = block_groups(h_parent, h_offsets, h_axes, h_dof, h_sensor_joint, h_sensor_offset, h_sensor_radius,
                         wrist_R, wrist_p, q, q_goal, g_dofs, g_dofs_ptr, g_own, g_own_ptr, g_chain, g_chain_ptr,
                         kinds, params, poses, near[4], tol, fractions)
    state = fk_kernel._state(j_parent, j_rotation, j_skew, j_skew2, j_offsets, j_dof, q2 * deg, base_R, base_p,
                             s_joint, s_offset, s_radius, v_joint, v_local, v_centre, v_radius)
    sph = state[2]
    centres = np.empty((touch_sensors.shape[0], 3))
    radii = np.empty(touch_sensors.shape[0])
    for i in range(touch_sensors.shape[0]):
        centres[i] = sph[touch_sensors[i], :3]
        radii[i] = sph[touch_sensors[i], 3]
    gaps = sensor_gaps(centres, radii, kinds, params, poses, near[4])
    for i in range(gaps.shape[0]):
        touching[i] = gaps[i] <= touch_distance
    return q2, ik, state, touching, 2, near


@njit(cache=True)
def glove_step(
        # the glove frame and GloveMapping.kernel_tables (server/live/mapping.py)
        values, m_dofs, m_ends, m_ratio, m_cpl_dst, m_cpl_src, m_cpl_ratio, m_lo, m_hi, m_offset, m_identity,
        # live_step's arguments, but the target and the goal posture, which come from the glove
        c_dofs, c_offsets, c_axes, c_tool_off, c_tool_rot, c_lower, c_upper, c_natural,
        ik_weight, ik_max_iterations, ik_null_gain, ik_damping, ik_max_step, ik_pos_tol, ik_ori_tol,
        j_parent, j_rotation, j_skew, j_skew2, j_offsets, j_dof, base_R, base_p,
        s_joint, s_offset, s_radius, v_joint, v_local, v_centre, v_radius, q, hc_joint,
        fingers, h_wrist, h_parent, h_offsets, h_axes, h_dof, h_sensor_joint, h_sensor_offset, h_sensor_radius,
        g_dofs, g_dofs_ptr, g_own, g_own_ptr, g_chain, g_chain_ptr, side_sensors, touch_sensors,
        reach_cap, margin, obj_kinds, obj_params, obj_poses, obj_bounds, obj_use, act_bounds, vol_use,
        vol_kinds, vol_params, vol_poses, vol_bounds, spheres, sph_use, tol, fractions, touch_distance):
    """One glove frame from its 16 values to the hand's new state in one compiled call:
    the mapping (``kernels.glove.glove_goal``: body-frame target, finger goal,
    couplings, limits) then :func:`live_step`. ``values`` must be finite (the caller
    checks: GloveMapping.check_values). Returns (goal posture, openness, *live_step's
    results)."""
    target, goal, openness, _ = glove_goal(values, q, m_dofs, m_ends, m_ratio, m_cpl_dst, m_cpl_src, m_cpl_ratio,
                                            m_lo, m_hi, m_offset, m_identity, fingers)
    q2, ik, state, touching, stage, near = live_step(
        c_dofs, c_offsets, c_axes, c_tool_off, c_tool_rot, c_lower, c_upper, c_natural, target,
        ik_weight, ik_max_iterations, ik_null_gain, ik_damping, ik_max_step, ik_pos_tol, ik_ori_tol,
        j_parent, j_rotation, j_skew, j_skew2, j_offsets, j_dof, base_R, base_p,
        s_joint, s_offset, s_radius, v_joint, v_local, v_centre, v_radius, q, hc_joint,
        fingers, h_wrist, h_parent, h_offsets, h_axes, h_dof, h_sensor_joint, h_sensor_offset, h_sensor_radius,
        g_dofs, g_dofs_ptr, g_own, g_own_ptr, g_chain, g_chain_ptr, goal, side_sensors, touch_sensors,
        reach_cap, margin, obj_kinds, obj_params, obj_poses, obj_bounds, obj_use, act_bounds, vol_use,
        vol_kinds, vol_params, vol_poses, vol_bounds, spheres, sph_use, tol, fractions, touch_distance)
    return goal, openness, q2, ik, state, touching, stage, near
