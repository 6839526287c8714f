#!/usr/bin/env python3
"""MuJoCo twin of the Rust physics bench, timed the same way, for the rapier/MuJoCo speed ratio.

The scene and the motion are those of `benches/physics.rs` in JSON mode (`XDIFF_BENCH_JSON`):
the Panda of `embodiments/panda.urdf` with the table and 3 boxes of `scene(true)`, driven for
`--steps` physics steps (default 2400 = 10 simulated s) through the joint trajectory

    q_i(t) = home_i + 0.3 sin(2π f_i t) rad,  f_i = 0.3 + 0.05 i Hz,  i = 0..6,  t = k·dt,

with qd_i = dq_i/dt as velocity feed-forward, no torque feed-forward (no gravity compensation),
the fingers held at 0.04 m. One warm-up run, then `--reps` timed runs on fresh data; the timed
loop is `d.ctrl[:] = table[k]; mj_step(m, d)` with the control table precomputed (the Python
overhead of that loop alone is measured and reported, not subtracted). MuJoCo runs on the
calling thread only (no thread pool is created).

What matches rapier (`src/sim.rs`, `src/embodiment/panda/robot.rs`, `benches/physics.rs`):
- geometry and inertials: the same URDF file (MuJoCo reads its capsules and boxes; capsule
  half-length = length/2 as rapier3d-urdf's `capsule_z`); MuJoCo fuses the fixed links
  (link0 into the world, the hand into link7), which changes no dynamics;
- dt = 1/240 s, gravity 9.81 m/s² along -z;
- armature 0.1 kg·m² (kg for the fingers) on all 9 DoFs, as rapier's `armature_mut()`;
- arm motors: rapier's force-based PD `kp (q* - q) + kd (qd* - qd)`, kp 4500/4500/3500/3500/
  2000/2000/2000 N·m/rad, kd = kp/10, clamped at the URDF effort (87/12 N·m). In MuJoCo: a
  position actuator (gain kp, bias -kp q - kv qd) with kv = kd and forcerange = effort; the
  velocity feed-forward is folded into the control, ctrl = q* + kd qd*/kp, which gives exactly
  the same force (rapier's `set_arm_motors` folds its torque feed-forward the same way);
- fingers: the same PD (2000 N/m, 50 N·s/m, 20 N) on both fingers, target 0.04 m, and finger 2
  coupled to finger 1 (rapier: a DoF coupling; MuJoCo: the joint equality it makes from the
  URDF `<mimic>`); joint position limits from the URDF in both;
- collision filtering: no robot self-contacts (rapier's DISABLE_SELF_CONTACTS), links 0–3 never
  touch the table (rapier's collision groups), everything else collides (contype/conaffinity);
- table slab (half extents 0.65 × 0.75 × 0.02 m, top at z = 0, centre x = 0.35) and floor slab
  (half 5 × 5 × 0.05 m, top at z = -0.75); 3 free boxes, 5 cm cubes, 0.1 kg (uniform inertia),
  at (0.45 + 0.1k, 0.2, 0.025), resting on the table;
- friction: 1.0 for robot and boxes, 0.5 for every pair with the table (rapier: the table's
  `Min` combine rule; MuJoCo: the table geom's priority 1, whose friction then wins); sliding
  friction only (condim 3; rapier has no torsional or rolling friction).

What differs, by design or because the engines differ:
- solver: rapier TGS-soft, 4 substeps (`num_solver_iterations`), 1 internal PGS iteration,
  1 stabilisation iteration; MuJoCo its defaults: Newton, up to 100 iterations (tolerance
  1e-8, up to 50 line-search iterations), pyramidal friction cones, warm start. The mean of
  MuJoCo's iterations per step is reported (`mujoco_solver_iters_mean`);
- integrator: MuJoCo `implicitfast` (what the menagerie Panda uses; actuator damping is then
  implicit, as rapier's motors are constraints solved implicitly). Plain Euler is unstable at
  these gains with dt = 1/240 (kv·dt/I ≈ 8 at joint 7);
- contact softness: rapier 120 Hz, damping ratio 1, mass-scaled; MuJoCo solref is set to the
  same (time constant 1/(2π·120) s, damping ratio 1) but MuJoCo's `refsafe` raises a time
  constant below 2·dt to 2·dt (≈ 19 Hz), and MuJoCo's impedance (solimp, default) has no rapier
  counterpart. Rapier's contact prediction distance and MuJoCo's margin 0 also differ;
- sleeping: rapier lets the 3 resting boxes sleep (rapier's default, as in `scene(true)`; the
  robot never sleeps); MuJoCo's sleeping is off by default (`--sleep` turns it on for the boxes'
  islands, mjENBL_SLEEP);
- contact recycling: `Sim::step` exempts the robot's colliders from rapier's manifold reuse;
  MuJoCo recomputes every contact every step;
- precision: rapier f32, MuJoCo f64.

Usage (not part of the test suite; needs `pip install mujoco numpy` from PyPI):

    XDIFF_BENCH_JSON=/tmp/rust_phys.json cargo bench --bench physics
    python3 benches/reference/mujoco_ref.py --rust-json /tmp/rust_phys.json --json

It prints the steps/s of both and the ratio rust/mujoco (> 1 means rapier is faster); `--json`
prints one JSON object instead (`rust_steps_s`, `mujoco_steps_s`, `ratio` and the details).
"""

import argparse
import json
import math
import os
import statistics
import time

import mujoco
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
URDF = os.path.join(HERE, "..", "..", "embodiments", "panda.urdf")

DT = 1.0 / 240.0
HOME = [0.0, 0.0, 0.0, -math.pi / 2, 0.0, math.pi / 2, -math.pi / 4]
AMPLITUDE = 0.3
HZ = [0.3 + 0.05 * i for i in range(7)]
KP = [4500.0, 4500.0, 3500.0, 3500.0, 2000.0, 2000.0, 2000.0]
KD = [k / 10.0 for k in KP]
ARMATURE = 0.1
FINGER_KP, FINGER_KD, FINGER_FORCE, FINGER_POS = 2000.0, 50.0, 20.0, 0.04
CONTACT_HZ, CONTACT_ZETA = 120.0, 1.0
ARM_JOINTS = [f"panda_joint{i}" for i in range(1, 8)]
FINGER_JOINTS = ["panda_finger_joint1", "panda_finger_joint2"]
# Links that never touch the table (src/embodiment/panda/robot.rs BASE_LINKS).
BASE_LINKS = {"world", "panda_link0", "panda_link1", "panda_link2", "panda_link3"}
# Collision bits: contact iff (type1 & aff2) or (type2 & aff1).
T_TABLE, T_BASE, T_ARM, T_OBJ = 1, 2, 4, 8
COLLIDE = {  # (contype, conaffinity)
    "table": (T_TABLE, T_ARM | T_OBJ),
    "base": (T_BASE, T_OBJ),
    "arm": (T_ARM, T_TABLE | T_OBJ),
    "object": (T_OBJ, T_TABLE | T_BASE | T_ARM | T_OBJ),
}
TABLE_HALF, TABLE_CX, FLOOR_Z = (0.65, 0.75, 0.02), 0.35, -0.75
GRIP, TABLE_FRICTION = 1.0, 0.5


def build(sleep=False):
    spec = mujoco.MjSpec.from_file(URDF)
    o = spec.option
    o.timestep = DT
    o.gravity = [0.0, 0.0, -9.81]
    o.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    if sleep:
        o.enableflags |= mujoco.mjtEnableBit.mjENBL_SLEEP
    solref = [1.0 / (2 * math.pi * CONTACT_HZ), CONTACT_ZETA]
    for g in spec.geoms:
        body = g.parent.name
        g.contype, g.conaffinity = COLLIDE["base" if body in BASE_LINKS else "arm"]
        g.friction = [GRIP, 0.005, 0.0001]
        g.solref = solref
    for j in spec.joints:
        j.armature = ARMATURE
    for name, kp, kd in zip(ARM_JOINTS, KP, KD):
        eff = spec.joint(name).actfrcrange[1]  # the URDF effort, which MuJoCo imports
        a = spec.add_actuator(name=f"a_{name}", target=name,
                              trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.set_to_position(kp=kp, kv=kd)
        a.forcelimited, a.forcerange = mujoco.mjtLimited.mjLIMITED_TRUE, [-eff, eff]
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    for name in FINGER_JOINTS:
        a = spec.add_actuator(name=f"a_{name}", target=name,
                              trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.set_to_position(kp=FINGER_KP, kv=FINGER_KD)
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-FINGER_FORCE, FINGER_FORCE]
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
    w = spec.worldbody
    for size, pos in [(TABLE_HALF, (TABLE_CX, 0.0, -TABLE_HALF[2])),
                      ((5.0, 5.0, 0.05), (0.0, 0.0, FLOOR_Z - 0.05))]:
        g = w.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=size, pos=pos)
        g.contype, g.conaffinity = COLLIDE["table"]
        g.friction, g.priority, g.solref = [TABLE_FRICTION, 0.005, 0.0001], 1, solref
    for k in range(3):
        b = w.add_body(name=f"box{k}", pos=[0.45 + 0.1 * k, 0.2, 0.025])
        b.add_freejoint()
        g = b.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.025] * 3, mass=0.1)
        g.contype, g.conaffinity = COLLIDE["object"]
        g.friction, g.solref = [GRIP, 0.005, 0.0001], solref
    m = spec.compile()
    return m


def trajectory(steps):
    """Control table (steps × nu) and the arm's target angles (steps × 7)."""
    t = np.arange(steps)[:, None] * DT
    w = 2 * math.pi * np.array(HZ)[None, :]
    ph = w * t
    q = np.array(HOME)[None, :] + AMPLITUDE * np.sin(ph)
    qd = AMPLITUDE * w * np.cos(ph)
    ctrl = np.empty((steps, 9))
    ctrl[:, :7] = q + np.array(KD) * qd / np.array(KP)
    ctrl[:, 7:] = FINGER_POS
    return ctrl, q


def reset(m):
    d = mujoco.MjData(m)
    for i, name in enumerate(ARM_JOINTS):
        d.qpos[m.joint(name).qposadr[0]] = HOME[i]
    for name in FINGER_JOINTS:
        d.qpos[m.joint(name).qposadr[0]] = FINGER_POS
    mujoco.mj_forward(m, d)
    return d


def timed_run(m, ctrl):
    d = reset(m)
    step = mujoco.mj_step
    t, c = time.perf_counter(), time.process_time()
    for row in ctrl:
        d.ctrl[:] = row
        step(m, d)
    return time.perf_counter() - t, time.process_time() - c


def check_run(m, ctrl, q_target):
    """Untimed: tracking error, box drift and solver iterations, as benches/physics.rs reports."""
    d = reset(m)
    arm = [m.joint(n).qposadr[0] for n in ARM_JOINTS]
    boxes = [m.body(f"box{k}").id for k in range(3)]
    p0 = d.xpos[boxes].copy()
    sq, mx, iters, ncon = 0.0, 0.0, [], []
    for row, qt in zip(ctrl, q_target):
        d.ctrl[:] = row
        mujoco.mj_step(m, d)
        e = d.qpos[arm] - qt
        sq += float(e @ e)
        mx = max(mx, float(np.abs(e).max()))
        iters.append(int(d.solver_niter[0]))
        ncon.append(int(d.ncon))
    drift = float(np.linalg.norm(d.xpos[boxes] - p0, axis=1).max())
    return {
        "rms_err_rad": math.sqrt(sq / (7 * len(ctrl))),
        "max_err_rad": mx,
        "box_drift_m": drift,
        "mujoco_solver_iters_mean": statistics.fmean(iters),
        "mujoco_contacts_mean": statistics.fmean(ncon),
    }


def overhead(ctrl, nu):
    """Seconds per step of the timed loop without mj_step (numpy row copy into d.ctrl)."""
    buf = np.zeros(nu)
    t = time.perf_counter()
    for row in ctrl:
        buf[:] = row
    return (time.perf_counter() - t) / len(ctrl)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rust-json", help="figures written by XDIFF_BENCH_JSON=... cargo bench --bench physics")
    ap.add_argument("--json", action="store_true", help="print one JSON object")
    ap.add_argument("--steps", type=int, help="physics steps per run (default: the Rust file's, else 2400)")
    ap.add_argument("--reps", type=int, default=7, help="timed runs after one warm-up")
    ap.add_argument("--sleep", action="store_true", help="enable MuJoCo's island sleeping (mjENBL_SLEEP)")
    args = ap.parse_args()
    rust = None
    if args.rust_json:
        with open(args.rust_json) as f:
            rust = json.load(f)
    steps = args.steps or (rust["steps"] if rust else 2400)
    m = build(sleep=args.sleep)
    ctrl, q_target = trajectory(steps)
    timed_run(m, ctrl)  # warm-up
    runs = [timed_run(m, ctrl) for _ in range(args.reps)]
    wall = [steps / w for w, _ in runs]
    cpu = [steps / c for _, c in runs]
    out = {
        "mujoco": mujoco.__version__,
        "mujoco_steps_s": statistics.median(wall),
        "mujoco_steps_s_best": max(wall),
        "mujoco_cpu_steps_s": statistics.median(cpu),
        "mujoco_steps_s_all": wall,
        "steps": steps,
        "reps": args.reps,
        "sleep": args.sleep,
        "mujoco_options": {
            "solver": mujoco.mjtSolver(m.opt.solver).name,
            "iterations": int(m.opt.iterations),
            "tolerance": float(m.opt.tolerance),
            "ls_iterations": int(m.opt.ls_iterations),
            "cone": mujoco.mjtCone(m.opt.cone).name,
            "integrator": mujoco.mjtIntegrator(m.opt.integrator).name,
            "timestep": float(m.opt.timestep),
        },
        "model": {"nbody": int(m.nbody), "ngeom": int(m.ngeom), "nv": int(m.nv),
                  "nu": int(m.nu), "neq": int(m.neq)},
        "python_loop_overhead_us_per_step": overhead(ctrl, m.nu) * 1e6,
    }
    out.update(check_run(m, ctrl, q_target))
    if rust:
        out["rust_steps_s"] = rust["rust_steps_s"]
        out["rust_steps_s_best"] = rust.get("rust_steps_s_best")
        out["ratio"] = rust["rust_steps_s"] / out["mujoco_steps_s"]
        if "rust_cpu_steps_s" in rust:
            out["ratio_cpu"] = rust["rust_cpu_steps_s"] / out["mujoco_cpu_steps_s"]
        out["rust"] = rust
        if rust["steps"] != steps:
            out["steps_mismatch"] = [rust["steps"], steps]
    if args.json:
        print(json.dumps(out, indent=2))
        return
    print(f"MuJoCo {out['mujoco']}: {out['mujoco_steps_s']:.0f} steps/s median "
          f"(best {out['mujoco_steps_s_best']:.0f}), {steps} steps × {args.reps}")
    print(f"  tracking RMS {out['rms_err_rad'] * 1e3:.2f} mrad, max {out['max_err_rad'] * 1e3:.2f} mrad, "
          f"box drift {out['box_drift_m'] * 1e3:.3f} mm, solver iterations {out['mujoco_solver_iters_mean']:.1f}/step")
    if rust:
        r = rust
        print(f"rapier: {r['rust_steps_s']:.0f} steps/s median (best {r['rust_steps_s_best']:.0f})")
        print(f"  tracking RMS {r['rms_err_rad'] * 1e3:.2f} mrad, max {r['max_err_rad'] * 1e3:.2f} mrad, "
              f"box drift {r['box_drift_m'] * 1e3:.3f} mm")
        print(f"ratio rust/mujoco: {out['ratio']:.3f} (> 1: rapier faster)")


if __name__ == "__main__":
    main()
